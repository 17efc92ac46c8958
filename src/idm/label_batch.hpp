// Pseudo-labeling many inputs: the library entry point of `owl idm label` (the model is passed in,
// so this needs no libtorch). Inputs are video files (any container FFmpeg reads) or OWAMcap
// recordings, given as files or directories (searched recursively, sorted). Shard I of N takes the
// inputs with index % N == I. Each output is written as OUT.tmp and renamed when complete; an
// output that exists and opens as a finished OWAMcap with d2e/idm_label metadata is skipped, so a
// preempted job resumes where it stopped. A bad input is reported and the others go on.
#pragma once

#include "idm/labeler.hpp"

#include <string>
#include <vector>

namespace d2e::idm {

struct BatchOptions {
  std::vector<std::string> inputs;
  std::string output;  // a directory; or a .mcap file when there is exactly one input
  unsigned shard_index = 0, shard_count = 1;
  bool overwrite = false;
  LabelConfig config;
  std::string prefix_path;  // few-shot prefix (GT.mcap); empty: none
  std::string model_path;   // for the metadata
  bool progress = true;
  bool trace = false;  // also write NAME.trace.txt beside NAME.mcap: every generation step's tokens, one line each
};

struct BatchItem {
  std::string input, output;
  enum Status { Labeled, Skipped, Failed } status = Failed;
  std::string error;
  LabelStats stats;
  ConsistencyReport checks;
};

struct BatchResult {
  std::vector<BatchItem> items;
  size_t labeled = 0, skipped = 0, failed = 0;
  double media_s = 0, wall_s = 0;
};

BatchResult label_batch(InferenceModel& model, const BatchOptions& opt);

// Shard from the environment: SLURM_ARRAY_TASK_ID with SLURM_ARRAY_TASK_COUNT (Slurm arrays), or
// JOB_COMPLETION_INDEX (Kubernetes indexed jobs) with `count` (or D2E_SHARD_COUNT). Returns false
// when none is set. Throws std::invalid_argument for inconsistent values.
bool shard_from_env(unsigned& index, unsigned& count, unsigned count_hint = 0);
// "I/N" -> index, count (throws std::invalid_argument).
void parse_shard(const std::string& text, unsigned& index, unsigned& count);

// The inputs (files as given, directories expanded to their videos and .mcap files), sorted, with
// the output path of each.
std::vector<std::pair<std::string, std::string>> plan_outputs(const std::vector<std::string>& inputs,
                                                              const std::string& output);
// Throws d2e::SameFileError (bad input) when an output the batch would write (OUT, OUT.tmp, the trace)
// is one of its inputs, the few-shot prefix recording or the model: before any work, nothing written.
void check_outputs(const BatchOptions& opt);
// True when `path` is a finished pseudo-label file (footer, summary, d2e/idm_label metadata).
bool output_complete(const std::string& path);
// Metadata recorded in every output.
std::map<std::string, std::string> label_metadata(const InferenceModel& model, const LabelConfig& cfg, int64_t tau_ns,
                                                  const std::string& model_path, const std::string& input,
                                                  const std::string& prefix);

}  // namespace d2e::idm
