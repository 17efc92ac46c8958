// owl data fsl: events -> tokens -> NEP-tau ordered, fixed-length packed sequences on disk.
#include "command.hpp"

#include "data/event_dataset.hpp"
#include "data/fsl.hpp"
#include "data/fsl_dataset.hpp"
#include "data/output_file.hpp"
#include "data_options.hpp"
#include "util/allocator.hpp"
#include "util/progress.hpp"
#include "util/same_file.hpp"

#include <fmt/format.h>

#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <thread>
#include <unistd.h>

using namespace d2e;

static owl::Command fsl_cmd{
    "data", "fsl",
    "Tokenize events and pack them into fixed-length sequences (NEP-tau), written as numpy arrays + JSONL",
    [](CLI::App& app) {
      struct Opts {
        std::string input, output;
        int seq_len = 8192;
        double tau_ms = 100.0;
        bool drop_imageless = false;
        std::string on_bad = "error";
        std::string split = "train";
        std::string nep_scope = "episode";
        unsigned threads = 0;
        owl::VocabOptions vocab;
      };
      auto o = std::make_shared<Opts>();
      app.add_option("INPUT", o->input,
                     "event input: an event dataset from `owl data events` (its --split is read), a JSONL file of "
                     "events, or a directory holding events.jsonl")
          ->required();
      app.add_option("-o,--output", o->output, "output dataset directory")->required();
      app.add_option("--seq-len", o->seq_len, "tokens per sequence")
          ->check(CLI::Range(1, 1 << 24))
          ->capture_default_str();
      app.add_option("--tau", o->tau_ms, "NEP-tau shift of action events in ms (0 = no reordering)")
          ->check(CLI::Range(0.0, 1e7))
          ->capture_default_str();
      app.add_option("--nep-scope", o->nep_scope,
                     "where the NEP-tau order is taken: episode (then packed, so a sequence holds the actions of "
                     "its first tau) or sequence (the reference: inside each packed sequence, which moves them "
                     "into the previous one; docs/data-quirks.md)")
          ->check(CLI::IsMember({"episode", "sequence"}))
          ->capture_default_str();
      app.add_flag("--drop-imageless", o->drop_imageless,
                   "drop sequences without any screen frame (the reference keeps them, see docs/data-quirks.md)");
      app.add_option("--on-bad", o->on_bad,
                     "events that cannot be encoded (vk > 255, flags > 0xFFF, scroll beyond +-9): "
                     "error, or skip and count")
          ->check(CLI::IsMember({"error", "skip"}))
          ->capture_default_str();
      app.add_option("--split", o->split, "event dataset: which split to pack")
          ->check(CLI::IsMember({"train", "test"}))
          ->capture_default_str();
      app.add_option("-j,--threads", o->threads,
                     "worker threads (default: all cores); the output does not depend on it");
      o->vocab.add(app);
      return owl::Run([o] {
        namespace fs = std::filesystem;
        std::string in = o->input, media_root;
        if (data::is_event_dataset(in)) {
          media_root = data::event_dataset_media_root(in);
          in = data::event_dataset_split_file(in, o->split);
        } else if (fs::is_directory(in)) {
          std::string dir = in;
          in = (fs::path(in) / "events.jsonl").string();
          if (!fs::exists(in)) {
            std::error_code ec;
            throw std::runtime_error(
                fs::exists(fs::path(dir) / "meta.json", ec)
                    ? dir + "/meta.json: not the meta.json of an event dataset (format " + data::kEventFormat +
                          " expected), and the directory holds no events.jsonl"
                    : dir +
                          ": not an event dataset (no meta.json: an `owl data events` output that is incomplete, or "
                          "another directory) and no events.jsonl");
          }
        }
        // The output must not be the input, its dataset, or hold a file of the same name, and it must be
        // writable: both checked before any work.
        if (!fs::exists(in)) throw std::runtime_error(in + ": no such file or directory");
        {
          std::vector<fs::path> inputs{o->input, in};
          if (data::is_event_dataset(o->input)) inputs.push_back(fs::path(in).parent_path());
          d2e::ensure_output_distinct(o->output, inputs, "output directory");
          for (const char* f : {"tokens.npy", "attention_mask.npy", "sequences.jsonl", "episodes.jsonl", "meta.json"})
            d2e::ensure_output_distinct(fs::path(o->output) / f, {in}, "output file");
          std::error_code ec;
          fs::create_directories(o->output, ec);
          if (ec) throw std::runtime_error(o->output + ": cannot create the output directory: " + ec.message());
          std::string probe = (fs::path(o->output) / ".write-test-XXXXXX").string();
          int fd = ::mkstemp(probe.data());
          if (fd < 0)
            throw std::runtime_error(o->output + ": cannot write to the output directory: " + std::strerror(errno));
          ::close(fd);
          fs::remove(probe, ec);
        }
        // An unwritable output fails now, not after reading and packing.
        fs::create_directories(o->output);
        { data::OutputFile probe(o->output + "/.write-test"); }
        const unsigned threads = o->threads ? o->threads : std::max(1u, std::thread::hardware_concurrency());
        {
          // util/allocator.hpp: a reused, huge-page-advised heap for the events (56 bytes each from JSONL
          // lines of ~140 bytes, in vectors that grow by doubling: the heap peaks near the input's size).
          std::error_code ec;
          const auto bytes = fs::file_size(in, ec);
          d2e::use_batch_allocator(ec ? 0 : bytes);
        }
        std::vector<data::Episode> episodes;
        {
          d2e::Progress reading("reading events", 0, "bytes");
          episodes = data::read_events_jsonl(in, &reading, threads);
          reading.finish();
        }
        auto enc = o->vocab.encoder();
        auto vocab = o->vocab.vocabulary(enc);
        data::FslConfig cfg;
        cfg.seq_len = o->seq_len;
        cfg.tau_ns = std::llround(o->tau_ms * 1e6);
        cfg.nep_scope = data::parse_nep_scope(o->nep_scope);
        cfg.drop_imageless = o->drop_imageless;
        cfg.media_root = media_root;
        cfg.on_bad = o->on_bad == "skip" ? data::BadEventPolicy::Skip : data::BadEventPolicy::Error;
        cfg.threads = threads;
        d2e::Progress progress("packing", 0, "sequences");
        auto res = data::write_fsl_dataset(episodes, enc, vocab, cfg, o->output, in, &progress);
        progress.finish();
        // Per-episode summary (from the build's own statistics, as written to episodes.jsonl), then totals.
        for (size_t i = 0; i < res.episodes.size(); ++i) {
          if (i == 20) {
            fmt::print("  ... {} more episodes (see {}/episodes.jsonl)\n", res.episodes.size() - 20, o->output);
            break;
          }
          const auto& st = res.episodes[i];
          uint64_t bad = 0;
          for (int k = 1; k < data::kEncodeProblems; ++k) bad += st.skipped_bad[k];
          fmt::print("  {}: {} sequences, {} keyboard / {} mouse/raw / {} screen events, {} clamped, {} skipped\n",
                     episodes[i].path, st.sequences, st.events[0], st.events[1], st.events[2], st.clamped_values,
                     bad + st.skipped_too_long);
        }
        const auto& t = res.total;
        uint64_t slots = res.sequences * static_cast<uint64_t>(cfg.seq_len);
        uint64_t bad = 0;
        for (auto b : t.skipped_bad) bad += b;
        fmt::print(
            "{}: {} episodes, {} sequences x {} tokens, {} events ({} keyboard, {} mouse/raw, {} screen), "
            "padding {:.1f}%, tau {} ms\n",
            o->output, episodes.size(), res.sequences, cfg.seq_len, t.events[0] + t.events[1] + t.events[2],
            t.events[0], t.events[1], t.events[2], slots ? 100.0 * (slots - t.tokens) / slots : 0.0, o->tau_ms);
        fmt::print(
            "  clamped deltas: {} (in {} mouse events); skipped: {} unencodable, {} longer than --seq-len; "
            "dropped image-less sequences: {}\n",
            t.clamped_values, t.clamped_events, bad, t.skipped_too_long, t.dropped_imageless);
        if (t.skipped_too_long > 0)
          std::fprintf(stderr,
                       "owl: warning: %llu events were dropped because they do not fit in one sequence of --seq-len %d "
                       "tokens (%llu events kept); raise --seq-len\n",
                       static_cast<unsigned long long>(t.skipped_too_long), cfg.seq_len,
                       static_cast<unsigned long long>(t.events[0] + t.events[1] + t.events[2]));
        if (res.sequences == 0) {
          // Not an error (the files are valid and empty), but never a silent success: say why.
          std::string why;
          if (episodes.empty()) why = fmt::format("the input has no episodes ({})", in);
          else if (t.dropped_imageless > 0)
            why = fmt::format("all {} sequence(s) had no screen frame and were dropped (--drop-imageless)",
                              t.dropped_imageless);
          else if (t.events[0] + t.events[1] + t.events[2] == 0)
            why = fmt::format("its {} episode(s) hold no encodable events", episodes.size());
          else why = "no sequence was filled";
          std::fprintf(stderr, "owl: warning: wrote 0 sequences to %s: %s; nothing to train on\n", o->output.c_str(),
                       why.c_str());
        }
        return 0;
      });
    }};
