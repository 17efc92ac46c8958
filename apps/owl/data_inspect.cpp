// owl data inspect: statistics of an FSL dataset and its first sequences as token text.
#include "command.hpp"

#include "data/factorized.hpp"
#include "data/fsl_dataset.hpp"

#include <fmt/format.h>

using namespace d2e;

static owl::Command inspect_cmd{
    "data", "inspect", "Show an FSL dataset's statistics and sequences as token text", [](CLI::App& app) {
      struct Opts {
        std::string dir;
        size_t show = 2, first = 0, chars = 3000;
        bool decode = false;
      };
      auto o = std::make_shared<Opts>();
      app.add_option("DIR", o->dir, "dataset directory written by `owl data fsl`")->required();
      app.add_option("-n,--sequences", o->show, "how many sequences to print")->capture_default_str();
      app.add_option("--first", o->first, "index of the first sequence to print")->capture_default_str();
      app.add_option("--chars", o->chars, "print at most this many characters of each sequence (0 = all)")
          ->capture_default_str();
      app.add_flag("--decode", o->decode, "also print the decoded events of each shown sequence");
      return owl::Run([o] {
        data::FslDataset ds(o->dir);
        const auto& meta = ds.meta();
        const auto& img = meta["config"]["image"];
        data::FactorizedEncoder enc(data::ImageTokenConfig{img["prefix"], img["token"], img["length"].get<int>(),
                                                           img["suffix"], img["placeholder"]});
        data::FactorizedIds ids(enc, ds.vocabulary());
        auto st = data::inspect_fsl(ds);
        double n = st.sequences ? static_cast<double>(st.sequences) : 1.0;
        fmt::print("{}: {} sequences x {} tokens, {} episodes, encoder {}, tau {} ms, pad id {}\n", o->dir,
                   st.sequences, ds.seq_len(), ds.episodes().size(), meta["config"]["encoder"].get<std::string>(),
                   meta["config"]["tau_ns"].get<int64_t>() / 1e6, meta["pad_token_id"].get<int>());
        fmt::print("tokens/sequence: mean {:.1f}, min {}, max {}; padding ratio {:.2f}%\n", st.tokens / n,
                   st.min_tokens, st.max_tokens,
                   st.tokens + st.padding ? 100.0 * st.padding / static_cast<double>(st.tokens + st.padding) : 0.0);
        fmt::print("events: {} keyboard, {} mouse/raw, {} screen ({:.1f} events/sequence)\n", st.events[0],
                   st.events[1], st.events[2], (st.events[0] + st.events[1] + st.events[2]) / n);
        fmt::print("frames/sequence: mean {:.2f}, min {}, max {} ({} frames)\n", st.frames / n, st.min_frames,
                   st.max_frames, st.frames);
        fmt::print("clamped mouse deltas: {} (in {} events); skipped at build: {} unencodable, {} too long\n",
                   st.clamped_values, st.clamped_events, st.skipped_bad, st.skipped_too_long);
        if (st.mismatches)
          fmt::print("WARNING: {} sequences disagree with their index (mask, token count or frames)\n", st.mismatches);
        for (size_t i = o->first; i < ds.size() && i < o->first + o->show; ++i) {
          const auto& info = ds.sequence(i);
          std::string text = ids.to_text(ds.tokens(i).subspan(0, info.num_tokens));
          if (o->chars && text.size() > o->chars)
            text = text.substr(0, o->chars) + fmt::format("... ({} chars)", text.size());
          std::string ep = info.episode < ds.episodes().size() ? ds.episodes()[info.episode].value("path", "?") : "?";
          fmt::print("\n--- sequence {} (episode {}, {} tokens, {} events, {} frames)\n{}\n", i, ep, info.num_tokens,
                     info.num_events, info.frames.size(), text);
          if (o->decode) {
            auto dec = ids.decode_sequence(ds.tokens(i).subspan(0, info.num_tokens), {.skip_invalid = true});
            for (const auto& e : dec.events) {
              if (e.kind == data::EventKind::Screen && e.uri_index < info.frames.size())
                fmt::print("  screen t={} frame {}@{}\n", e.timestamp_ns, info.frames[e.uri_index].uri,
                           info.frames[e.uri_index].pts_ns);
              else fmt::print("  {}\n", data::to_string(e));
            }
            if (dec.invalid) fmt::print("  ({} undecodable events)\n", dec.invalid);
          }
        }
        return 0;
      });
    }};
