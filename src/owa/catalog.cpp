#include "owa/catalog.hpp"

#include "owa/reader.hpp"

#include <nlohmann/json.hpp>

#include <set>

namespace d2e::owa {

using ojson = nlohmann::ordered_json;

namespace {
std::string type_of_schema(const ojson& p) {
  if (p.contains("$ref")) {
    std::string r = p["$ref"].get<std::string>();
    auto slash = r.rfind('/');
    return slash == std::string::npos ? r : r.substr(slash + 1);
  }
  if (p.contains("anyOf")) {
    std::string s;
    for (const auto& alt : p["anyOf"]) {
      if (!s.empty()) s += " | ";
      s += type_of_schema(alt);
    }
    return s;
  }
  if (p.contains("enum")) {
    std::string s = "enum(";
    bool first = true;
    for (const auto& v : p["enum"]) {
      if (!first) s += ',';
      s += v.dump();
      first = false;
    }
    return s + ")";
  }
  std::string t = p.contains("type") && p["type"].is_string() ? p["type"].get<std::string>() : "any";
  if (t == "array") {
    if (p.contains("prefixItems")) {
      std::string s = "[";
      bool first = true;
      for (const auto& it : p["prefixItems"]) {
        if (!first) s += ", ";
        s += type_of_schema(it);
        first = false;
      }
      return s + "]";
    }
    if (p.contains("items")) return "array[" + type_of_schema(p["items"]) + "]";
  }
  return t;
}
}  // namespace

std::vector<PropertyInfo> schema_properties(const TypeInfo& type) {
  std::vector<PropertyInfo> out;
  ojson s = ojson::parse(type.schema);
  std::set<std::string> required;
  if (s.contains("required"))
    for (const auto& r : s["required"]) required.insert(r.get<std::string>());
  for (const auto& [name, p] : s["properties"].items()) {
    PropertyInfo pi;
    pi.name = name;
    pi.type = type_of_schema(p);
    pi.required = required.count(name) > 0;
    if (p.contains("description")) pi.description = p["description"].get<std::string>();
    if (p.contains("default")) pi.default_value = p["default"].dump();
    out.push_back(std::move(pi));
  }
  return out;
}

std::string schema_description(const TypeInfo& type) {
  ojson s = ojson::parse(type.schema);
  return s.contains("description") ? s["description"].get<std::string>() : std::string();
}

std::string example_json(MessageType type) {
  switch (type) {
    case MessageType::KeyboardEvent: return R"({"event_type":"press","vk":84})";
    case MessageType::KeyboardState: return R"({"buttons":[179,84]})";
    case MessageType::MouseEvent: return R"({"event_type":"click","x":872,"y":579,"button":"left","pressed":true})";
    case MessageType::MouseState: return R"({"x":852,"y":614,"buttons":["left"]})";
    case MessageType::RawMouseEvent:
      return R"({"last_x":3,"last_y":-2,"us_flags":0,"button_flags":1025,"button_data":120,"device_handle":65539,"timestamp":1751017792129876000})";
    case MessageType::ScreenCaptured:
      return R"({"utc_ns":1751017792293127800,"source_shape":[584,792],"shape":[584,792],"media_ref":{"uri":"example.mkv","pts_ns":0}})";
    case MessageType::WindowInfo:
      return R"({"title":"ZType – Typing Game - Type to Shoot - Chromium","rect":[642,264,1242,1064],"hWnd":7800890})";
    case MessageType::PointerBallisticsConfig: return to_json(PointerBallisticsConfig{});
  }
  return "{}";
}

std::map<std::string, std::vector<std::string>> validate_registry() {
  std::map<std::string, std::vector<std::string>> out;
  for (const auto& t : message_types()) {
    auto& problems = out[std::string(t.name)];
    if (t.name.find('/') == std::string_view::npos) problems.push_back("type name has no domain ('domain/Type')");
    if (find_type(t.name) != &t) problems.push_back("name does not resolve to this type");
    try {
      ojson s = ojson::parse(t.schema);
      if (!s.is_object()) problems.push_back("schema is not a JSON object");
      else if (!s.contains("properties") || !s["properties"].is_object())
        problems.push_back("schema has no properties");
      else if (s.value("title", "") != t.class_name) problems.push_back("schema title is not the class name");
    } catch (const std::exception& e) {
      problems.push_back(std::string("schema is not valid JSON: ") + e.what());
    }
    try {
      std::string ex = example_json(t.type);
      if (to_json(decode(t.type, ex)) != ex) problems.push_back("example does not round-trip");
    } catch (const std::exception& e) {
      problems.push_back(std::string("example fails: ") + e.what());
    }
  }
  return out;
}

FileValidation validate_file(const std::string& path, size_t max_errors, bool allow_non_owa) {
  FileValidation v;
  ReaderOptions o;
  o.allow_non_owa = allow_non_owa;
  std::set<std::string> unknown;
  o.warn = [](const std::string&) {};
  Reader r(path, o);
  r.for_each({}, [&](const McapMessage& m) {
    ++v.messages;
    if (!m.type) {
      ++v.unknown_type;
      unknown.insert(m.schema_name.empty() ? "(no schema)" : std::string(m.schema_name));
      return true;
    }
    try {
      m.decode();
      ++v.valid;
    } catch (const Error& e) {
      ++v.invalid;
      ++v.invalid_per_topic[std::string(m.topic)];
      if (v.errors.size() < max_errors) v.errors.push_back(e.what());
    }
    return true;
  });
  v.unknown_types.assign(unknown.begin(), unknown.end());
  return v;
}

}  // namespace d2e::owa
