// owl data vocab: writes the event-token vocabulary (JSON) with the ids a dataset would use.
#include "command.hpp"

#include "data_options.hpp"

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>

static owl::Group data_group{"data", "Build and inspect training data: event tokenizer, NEP-tau, FSL packing"};

static owl::Command vocab_cmd{
    "data", "vocab", "Write the factorized event vocabulary (token -> id) as JSON", [](CLI::App& app) {
      auto opt = std::make_shared<owl::VocabOptions>();
      auto out = std::make_shared<std::string>();
      opt->add(app);
      app.add_option("-o,--output", *out, "output file (default: stdout)");
      return owl::Run([opt, out] {
        auto enc = opt->encoder();
        auto vocab = opt->vocabulary(enc);
        std::string text = vocab.to_json().dump(1) + "\n";
        if (out->empty()) {
          std::cout << text;
        } else {
          std::ofstream f(*out);
          if (!f) throw std::runtime_error(*out + ": cannot create");
          f << text;
          f.flush();
          if (!f) {
            f.close();
            if (std::filesystem::is_regular_file(*out))
              std::remove(out->c_str());  // no empty or partial output left behind
            throw std::runtime_error(*out + ": write failed (no space left?); nothing was written");
          }
          std::fprintf(stderr, "%s: %zu tokens (%zu added after host size %lld), pad id %d\n", out->c_str(),
                       vocab.sorted_tokens().size(), vocab.added_count(), static_cast<long long>(vocab.host_size()),
                       vocab.pad_id());
        }
        return 0;
      });
    }};
