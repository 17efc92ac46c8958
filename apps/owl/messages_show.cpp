// owl messages show TYPE: fields, schema and an example of one message type.
#include "command.hpp"

#include "owa/catalog.hpp"
#include "owa/json.hpp"

#include <cstdio>

using namespace d2e;

static owl::Command show{
    "messages", "show", "Describe one message type: fields, JSON schema, example", [](CLI::App& app) {
      struct Args {
        std::string type, format = "text";
        bool example = false;
      };
      auto a = std::make_shared<Args>();
      app.add_option("TYPE", a->type, "message type, e.g. desktop/KeyboardEvent")->required();
      app.add_option("--output-format", a->format, "text, json or schema")
          ->check(CLI::IsMember({"text", "rich", "json", "schema"}));
      app.add_flag("-e,--example", a->example, "also print an example message");
      return owl::Run([a] {
        const owa::TypeInfo* t = owa::find_type(a->type);
        if (!t) {
          std::string known;
          for (const auto& m : owa::message_types()) known += "\n  " + std::string(m.name);
          throw std::runtime_error("unknown message type '" + a->type + "'; known types:" + known);
        }
        if (a->format == "schema") {
          std::printf("%s\n", owa::json::pretty(t->schema).c_str());
          return 0;
        }
        if (a->format == "json") {
          std::string out = "{\"message_type\":";
          owa::json::append_string(out, t->name);
          out += ",\"class_name\":";
          owa::json::append_string(out, t->class_name);
          out += ",\"module\":";
          owa::json::append_string(out, t->module);
          out += ",\"type_id\":";
          owa::json::append_string(out, t->name);
          out += ",\"domain\":";
          owa::json::append_string(out, t->domain);
          out += ",\"schema\":";
          out += t->schema;
          if (a->example) {
            out += ",\"example\":";
            out += owa::example_json(t->type);
          }
          out += '}';
          std::printf("%s\n", owa::json::pretty(out).c_str());
          return 0;
        }
        std::printf("%s\n", std::string(t->name).c_str());
        std::printf("  Class Name: %s\n  Module:     %s\n  Domain:     %s\n  Type ID:    %s\n  Topic:      %s\n\n",
                    std::string(t->class_name).c_str(), std::string(t->module).c_str(), std::string(t->domain).c_str(),
                    std::string(t->name).c_str(), t->topic.empty() ? "(metadata)" : std::string(t->topic).c_str());
        std::string desc = owa::schema_description(*t);
        if (!desc.empty()) std::printf("%s\n\n", desc.c_str());
        std::printf("%-16s %-40s %-8s %s\n", "Property", "Type", "Required", "Description");
        std::printf("%s\n", std::string(90, '-').c_str());
        for (const auto& p : owa::schema_properties(*t)) {
          std::string d = p.description;
          if (!p.default_value.empty()) d += (d.empty() ? "" : " ") + std::string("(default ") + p.default_value + ")";
          std::printf("%-16s %-40s %-8s %s\n", p.name.c_str(), p.type.c_str(), p.required ? "\xE2\x9C\x93" : "",
                      d.c_str());
        }
        std::printf("\nJSON schema:\n%s\n", owa::json::pretty(t->schema).c_str());
        if (a->example) std::printf("\nExample:\n%s\n", owa::example_json(t->type).c_str());
        return 0;
      });
    }};
