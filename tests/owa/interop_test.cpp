// A file written by d2e's OWAMcap writer opens with @mcap/core (the TypeScript
// reference reader) and every payload parses as the JSON its schema describes.
// Needs node and the npm packages of tests/interop (scripts/setup.sh installs
// them); skipped when they are missing.
#include "owa/migrate.hpp"
#include "owa/writer.hpp"
#include "run_program.hpp"
#include "test_util.hpp"

#include <gtest/gtest.h>

#include <cstdio>
#include <cstdlib>

using namespace d2e;
using namespace owa;
using owa_test::TempDir;
namespace fs = std::filesystem;

namespace {
std::string node_modules() {
  if (const char* env = std::getenv("D2E_INTEROP_NODE_MODULES")) return env;
  return std::string(D2E_SOURCE_DIR) + "/tests/interop/node_modules";
}

std::string run_check(const std::string& file, int* rc) {
  std::string cmd = "node " + std::string(D2E_SOURCE_DIR) + "/tests/owa/owamcap_check.cjs " + node_modules() + " " +
                    file + " 2>&1";
  auto r = d2e_test::run_program(cmd);
  *rc = r.rc;
  return r.out;
}

bool available() {
  return std::system("node --version > /dev/null 2>&1") == 0 && fs::exists(node_modules() + "/@mcap/core") &&
         fs::exists(node_modules() + "/@mcap/support");
}
}  // namespace

TEST(OwaInterop, TypeScriptReaderAcceptsD2eFiles) {
  if (!available()) GTEST_SKIP() << "node or @mcap/core missing (run scripts/setup.sh)";
  TempDir dir;
  std::string path = dir.file("d2e.mcap");
  {
    Writer w(path);
    w.write_metadata(std::string(PointerBallisticsConfig::kMetadataName), PointerBallisticsConfig{}.to_metadata());
    uint64_t t = 1751017792129876000ULL;
    w.write("window", t++, WindowInfo{"*test.txt - 메모장", {360, 307, 1278, 891}, 1052976});
    w.write("keyboard/state", t++, KeyboardState{{179, 84}, {}});
    w.write("mouse/state", t++, MouseState{1, 2, {MouseButton::Left}, {}});
    for (int i = 0; i < 3000; ++i) {
      ScreenCaptured s;
      s.utc_ns = static_cast<int64_t>(t);
      s.source_shape = Shape{1025, 1017};
      s.shape = Shape{1025, 1017};
      s.media_ref = MediaRef{"d2e.mkv", int64_t{i} * 16666667};
      w.write("screen", t++, s);
      w.write("keyboard", t++, KeyboardEvent{KeyEventType::Press, 65, static_cast<int64_t>(t)});
      w.write("mouse", t++, MouseEvent{MouseEventType::Click, -5, 7, MouseButton::X1, true, {}, {}, {}});
      w.write("mouse/scroll", t++, MouseEvent{MouseEventType::Scroll, 1, 2, {}, {}, 0, -1, {}});
      RawMouseEvent r;
      r.last_x = -i;
      r.button_flags = raw_mouse::kWheel;
      r.button_data = 65416;
      r.device_handle = 65539;
      r.timestamp = static_cast<int64_t>(t);
      w.write("mouse/raw", t++, r);
    }
    w.close();
  }
  int rc = -1;
  std::string out = run_check(path, &rc);
  EXPECT_EQ(rc, 0) << out;
  EXPECT_NE(out.find("\"messages\":15003"), std::string::npos) << out;
  EXPECT_NE(out.find("\"schemas\":7"), std::string::npos) << out;
  EXPECT_NE(out.find("pointer_ballistics_config"), std::string::npos) << out;

  // The migrated real recordings, too.
  for (const char* stem : {"0.4.2", "0.5.1"}) {
    std::string p = owa_test::copy_sample(dir, stem);
    MigrateOptions o;
    o.backup = false;
    migrate_file(p, o);
    out = run_check(p, &rc);
    EXPECT_EQ(rc, 0) << stem << ": " << out;
  }
}
