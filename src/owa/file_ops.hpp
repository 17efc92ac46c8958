// Safe rewriting of OWAMcap files: every tool writes a temporary file next to
// the target, verifies it, and only then replaces the original (keeping
// `<file>.backup` unless told not to). A failure leaves the original untouched.
#pragma once

#include "owa/reader.hpp"
#include "owa/writer.hpp"

#include <functional>
#include <string>

namespace d2e::owa {

// A fresh temporary path in the folder of `target` (".<name>.tmp-XXXXXX.mcap").
std::string temp_path_for(const std::string& target);

// Removes a file on destruction unless released (for temporary outputs).
class TempFile {
 public:
  explicit TempFile(std::string path) : path_(std::move(path)) {}
  ~TempFile();
  TempFile(const TempFile&) = delete;
  TempFile& operator=(const TempFile&) = delete;
  const std::string& path() const { return path_; }
  void release() { path_.clear(); }

 private:
  std::string path_;
};

// Replaces `original` by `replacement` atomically (rename). With keep_backup,
// the original's bytes stay at `<original>.backup` (an existing backup is an
// error, checked before anything changes). Returns the backup path ("" if none).
std::string replace_file(const std::string& original, const std::string& replacement, bool keep_backup);
std::string backup_path_for(const std::string& original);

// Throws Error when the file's summary CRC does not match (the Footer records one and the
// summary bytes differ): rewriting from a damaged summary would pass wrong channels or
// schemas into a new file whose own CRCs are right. `operation` names the refused rewrite.
// Every tool that rewrites a file calls this before reading it.
void require_intact_summary(const std::string& path, const std::string& operation);

struct RewriteStats {
  uint64_t read = 0, written = 0, changed = 0, dropped = 0, metadata = 0;
};

// What a rewrite does with one message: keep it (possibly with new JSON) or drop it.
struct MessageEdit {
  bool keep = true;
  bool changed = false;
  std::string json;  // used when changed
};
using MessageEditor = std::function<void(const McapMessage& in, MessageEdit& edit)>;

// Copies every message of `in` (log-time order) and, with copy_metadata, every
// metadata record to a new OWAMcap file `out`, applying `edit`. Channels keep
// their topics, schemas and order. Shows progress when `progress` is set.
RewriteStats rewrite_mcap(const std::string& in, const std::string& out, const MessageEditor& edit,
                          bool copy_metadata = true, bool progress = false, ReaderOptions reader_options = {});

// Verifies that file `b` holds exactly the messages of `a` as re-encoded by
// `expected` (same topic, log time and JSON; ties in log time compared as sets)
// and the same metadata names. Throws Error naming the first difference.
using ExpectedJson = std::function<std::string(const McapMessage& a)>;
void verify_rewrite(const std::string& a, const std::string& b, const ExpectedJson& expected,
                    const std::function<bool(const McapMessage&)>& keep = {}, bool check_metadata = true);

}  // namespace d2e::owa
