// d2e::same_file / ensure_output_distinct: one file under every other spelling of its path
// (./, .., a symlinked folder, a symlink, a hard link) is the same file; a not-yet-existing
// output is compared by its resolved folder + name.
#include "util/same_file.hpp"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <unistd.h>

namespace fs = std::filesystem;

namespace {

struct Dir {
  fs::path p = fs::temp_directory_path() / ("d2e_same_file_" + std::to_string(::getpid()));
  Dir() {
    fs::remove_all(p);
    fs::create_directories(p / "a");
    std::ofstream(p / "a" / "x.mcap") << "x";
    std::ofstream(p / "a" / "y.mcap") << "y";
  }
  ~Dir() { fs::remove_all(p); }
};

}  // namespace

TEST(SameFile, OtherSpellingsLinksAndHardLinks) {
  Dir d;
  const fs::path x = d.p / "a" / "x.mcap";
  fs::create_symlink(x, d.p / "link.mcap");
  fs::create_hard_link(x, d.p / "hard.mcap");
  fs::create_directory_symlink(d.p / "a", d.p / "alias");
  for (const fs::path& other : {d.p / "a" / "." / "x.mcap", d.p / "a" / ".." / "a" / "x.mcap", d.p / "link.mcap",
                                d.p / "hard.mcap", d.p / "alias" / "x.mcap"}) {
    EXPECT_TRUE(d2e::same_file(x, other)) << other;
    EXPECT_THROW(d2e::ensure_output_distinct(other, {d.p / "a" / "y.mcap", x}), d2e::SameFileError) << other;
  }
  // relative spellings
  const fs::path cwd = fs::current_path();
  fs::current_path(d.p);
  EXPECT_TRUE(d2e::same_file("a/x.mcap", "./a/x.mcap"));
  EXPECT_TRUE(d2e::same_file("a/x.mcap", "alias/../a/x.mcap"));
  fs::current_path(cwd);
  EXPECT_FALSE(d2e::same_file(x, d.p / "a" / "y.mcap"));
  EXPECT_NO_THROW(d2e::ensure_output_distinct(d.p / "a" / "y.mcap", {x}));
}

TEST(SameFile, NotYetExistingOutputs) {
  Dir d;
  fs::create_directory_symlink(d.p / "a", d.p / "alias");
  const fs::path x = d.p / "a" / "x.mcap";
  EXPECT_FALSE(d2e::same_file(d.p / "a" / "new.mkv", x));  // does not exist: not an input
  // two spellings of one future file
  EXPECT_TRUE(d2e::same_file(d.p / "a" / "new.mkv", d.p / "alias" / "." / "new.mkv"));
  EXPECT_FALSE(d2e::same_file(d.p / "a" / "new.mkv", d.p / "a" / "new2.mkv"));
  try {
    d2e::ensure_output_distinct(d.p / "alias" / "x.mcap", {x}, "output video");
    FAIL();
  } catch (const d2e::SameFileError& e) {
    const std::string m = e.what();
    EXPECT_NE(m.find("output video"), std::string::npos) << m;
    EXPECT_NE(m.find("same file"), std::string::npos) << m;
  }
  EXPECT_THROW(d2e::ensure_distinct_inputs({x, d.p / "a" / "y.mcap", d.p / "alias" / "x.mcap"}), d2e::SameFileError);
  EXPECT_NO_THROW(d2e::ensure_distinct_inputs({x, d.p / "a" / "y.mcap"}));
}
