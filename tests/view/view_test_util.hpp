// Helpers of the view tests: a server on a free port in this process, temporary folders, and a
// pseudo-label file made from a real recording.
#pragma once

#include "view/server.hpp"

#include <filesystem>
#include <memory>
#include <string>
#include <thread>

namespace d2e::view_test {

std::filesystem::path owamcap_dir();  // ../shared/testdata/owamcap

struct TempDir {
  std::filesystem::path path;
  TempDir();
  ~TempDir();
};

// A server on 127.0.0.1 and a free port, running in a thread until destroyed.
struct RunningServer {
  std::unique_ptr<d2e::view::Server> server;
  std::thread thread;
  int port = 0;
  explicit RunningServer(const std::filesystem::path& root);
  explicit RunningServer(d2e::view::ServerOptions options);  // options.port is replaced by 0 (a free port)
  ~RunningServer();
};

// A pseudo-label file in the form `owl idm label` writes (screen, keyboard, mouse/raw) from the
// recording `gt`: its screens, and its keyboard events except every third press/release pair.
void write_pseudo_labels(const std::string& gt, const std::string& out);

// `owl data events` of the shared recordings into DIR/ev and `owl data fsl` of it into DIR/fsl; false when
// either command fails.
bool make_fsl_dataset(const std::filesystem::path& dir);

}  // namespace d2e::view_test
