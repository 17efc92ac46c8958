// owl: the d2e toolkit's command-line entry point (`owl mcap ...`, `owl video ...`, ...).
#include "command.hpp"

#include "read_flags.hpp"
#include "util/error.hpp"

#include <cstdio>
#include <map>

namespace owl {

std::vector<CommandSpec>& command_registry() {
  static std::vector<CommandSpec> registry;
  return registry;
}

static std::map<std::string, std::string>& group_descriptions() {
  static std::map<std::string, std::string> groups;
  return groups;
}

Group::Group(std::string name, std::string description) {
  group_descriptions()[std::move(name)] = std::move(description);
}

}  // namespace owl

int main(int argc, char** argv) {
  CLI::App app{"owl: tools for OWAMcap desktop recordings, video and training data (d2e)", "owl"};
  app.require_subcommand(1);
  app.set_version_flag("--version", std::string("owl (d2e) ") + D2E_VERSION);

  std::map<std::string, CLI::App*> groups;
  owl::Run selected;
  for (auto& spec : owl::command_registry()) {
    CLI::App* parent = &app;
    if (!spec.group.empty()) {
      auto it = groups.find(spec.group);
      if (it == groups.end()) {
        auto desc = owl::group_descriptions()[spec.group];
        auto* g = app.add_subcommand(spec.group, desc.empty() ? spec.group + " commands" : desc);
        g->require_subcommand(1);
        it = groups.emplace(spec.group, g).first;
      }
      parent = it->second;
    }
    CLI::App* sub = parent->add_subcommand(spec.name, spec.description);
    owl::add_read_flags(*sub, spec.group, spec.name);
    auto run = std::make_shared<owl::Run>();
    *run = spec.setup(*sub);
    sub->callback([run, &selected] { selected = *run; });
  }

  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    int rc = app.exit(e);
    return rc == 0 ? 0 : 2;
  }
  try {
    return selected ? selected() : 0;
  } catch (const owl::UsageError& e) {
    std::fprintf(stderr, "owl: %s\n", e.what());
    return 2;
  } catch (...) {
    return d2e::report_exception("owl");  // 1 bad input, 3 a bug in d2e (util/error.hpp)
  }
}
