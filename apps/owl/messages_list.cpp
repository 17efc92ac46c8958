// owl messages list: the registered OWA message types.
#include "command.hpp"

#include "owa/catalog.hpp"
#include "owa/json.hpp"

#include <cstdio>
#include <regex>

using namespace d2e;

static owl::Group messages_group{"messages", "List, describe and validate OWA message types"};

static owl::Command list{
    "messages", "list", "List the OWA message types (domain/Type) with their class names", [](CLI::App& app) {
      struct Args {
        std::vector<std::string> types;
        std::string domain, search, format = "table";
        bool verbose = false, case_sensitive = false;
        size_t limit = 50;
      };
      auto a = std::make_shared<Args>();
      app.add_option("TYPES", a->types, "only these types");
      app.add_option("-d,--domain", a->domain, "only this domain (e.g. desktop)");
      app.add_option("-s,--search", a->search, "regular expression matched against the type name");
      app.add_option("--output-format", a->format, "table or json")->check(CLI::IsMember({"table", "json"}));
      app.add_flag("-v,--verbose", a->verbose, "also show the module and the schema properties");
      app.add_flag("-c,--case-sensitive", a->case_sensitive, "case-sensitive --search");
      app.add_option("-l,--limit", a->limit, "show at most N types");
      return owl::Run([a] {
        std::regex re;
        if (!a->search.empty()) {
          try {
            re = std::regex(a->search, a->case_sensitive ? std::regex::ECMAScript : std::regex::icase);
          } catch (const std::regex_error& e) {
            throw owl::UsageError("--search: invalid regular expression: " + std::string(e.what()));
          }
        }
        std::vector<const owa::TypeInfo*> sel;
        for (const auto& t : owa::message_types()) {
          if (!a->types.empty() && std::find(a->types.begin(), a->types.end(), std::string(t.name)) == a->types.end())
            continue;
          if (!a->domain.empty() && t.domain != a->domain) continue;
          if (!a->search.empty() && !std::regex_search(std::string(t.name), re)) continue;
          sel.push_back(&t);
        }
        size_t shown = std::min(sel.size(), a->limit);
        if (a->format == "json") {
          std::string out = "{";
          for (size_t i = 0; i < shown; ++i) {
            const auto& t = *sel[i];
            if (i) out += ',';
            owa::json::append_string(out, t.name);
            out += ":{\"class_name\":";
            owa::json::append_string(out, t.class_name);
            out += ",\"module\":";
            owa::json::append_string(out, t.module);
            out += ",\"domain\":";
            owa::json::append_string(out, t.domain);
            if (a->verbose) {
              out += ",\"schema\":";
              out += t.schema;
            }
            out += '}';
          }
          out += '}';
          std::printf("%s\n", owa::json::pretty(out).c_str());
          return 0;
        }
        std::printf("%-32s %-8s %-24s%s\n", "Message Type", "Domain", "Class Name",
                    a->verbose ? " Module / Schema Properties" : "");
        std::printf("%s\n", std::string(a->verbose ? 110 : 66, '-').c_str());
        for (size_t i = 0; i < shown; ++i) {
          const auto& t = *sel[i];
          std::string extra;
          if (a->verbose) {
            auto props = owa::schema_properties(t);
            extra = " " + std::string(t.module) + " / ";
            for (size_t k = 0; k < props.size() && k < 5; ++k) extra += (k ? ", " : "") + props[k].name;
            if (props.size() > 5) extra += ", ...";
          }
          std::printf("%-32s %-8s %-24s%s\n", std::string(t.name).c_str(), std::string(t.domain).c_str(),
                      std::string(t.class_name).c_str(), extra.c_str());
        }
        std::printf("\nTotal: %zu message types\n", shown);
        return 0;
      });
    }};
