#include "view_test_util.hpp"

#include "owa/reader.hpp"
#include "owa/writer.hpp"

#include <cstdlib>
#include <map>
#include <stdexcept>
#include <stdlib.h>

namespace fs = std::filesystem;

namespace d2e::view_test {

fs::path owamcap_dir() { return fs::path(D2E_SHARED_DIR) / "testdata" / "owamcap"; }

TempDir::TempDir() {
  std::string t = (fs::temp_directory_path() / "d2e-view-test-XXXXXX").string();
  if (!mkdtemp(t.data())) throw std::runtime_error("mkdtemp failed");
  path = t;
}
TempDir::~TempDir() {
  std::error_code ec;
  fs::remove_all(path, ec);
}

RunningServer::RunningServer(const fs::path& root)
    : RunningServer([&] {
        d2e::view::ServerOptions o;
        o.root = root;
        return o;
      }()) {}
RunningServer::RunningServer(d2e::view::ServerOptions o) {
  o.port = 0;
  server = std::make_unique<d2e::view::Server>(o);
  port = server->bind();
  thread = std::thread([this] { server->run(); });
}
RunningServer::~RunningServer() {
  server->stop();
  thread.join();
}

bool make_fsl_dataset(const std::filesystem::path& dir) {
  const std::string owl = std::string(D2E_BINARY_DIR) + "/apps/owl/owl";
  const std::string ev = (dir / "ev").string(), fsl = (dir / "fsl").string();
  return std::system(
             (owl + " data events '" + owamcap_dir().string() + "' --output '" + ev + "' >/dev/null 2>&1").c_str()) ==
             0 &&
         std::system((owl + " data fsl '" + ev + "' --output '" + fsl + "' >/dev/null 2>&1").c_str()) == 0;
}

void write_pseudo_labels(const std::string& gt, const std::string& out) {
  owa::Reader r(gt);
  owa::Writer w(out);
  std::map<int64_t, int> presses;  // vk -> presses seen
  std::map<int64_t, bool> dropping;
  owa::McapMessage m;
  auto cur = r.messages(owa::ReadFilter::only({"screen", "keyboard"}));
  while (cur.next(m)) {
    auto d = m.decode();
    if (!d) continue;
    if (auto* k = std::get_if<owa::KeyboardEvent>(&*d)) {
      if (k->event_type == owa::KeyEventType::Press) dropping[k->vk] = (presses[k->vk]++ % 3) == 2;
      if (dropping[k->vk]) continue;
    }
    w.write(m.topic, m.log_time, *d);
  }
  w.close();
}

}  // namespace d2e::view_test
