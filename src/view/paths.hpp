// Which files `owl view` may serve: only those under its root folder (PATH). A request names a
// file by its path relative to the root; absolute paths, ".." components, NUL bytes and
// symbolic links that lead out of the root are refused (HttpError 403), missing files are 404.
// When PATH is one file, the root folder is its folder, but only that file and the files added
// with allow() (its video) are served or listed: nothing else of the folder.
#pragma once

#include <filesystem>
#include <string>
#include <string_view>
#include <vector>

namespace d2e::view {

class Root {
 public:
  // root: an existing folder or file (a file: see above and default_entry()).
  explicit Root(const std::filesystem::path& root);

  bool single_file() const { return !default_entry_.empty(); }
  // One file: also serve `canonical` (a file the served one references), if it lies under dir().
  void allow(const std::filesystem::path& canonical);

  const std::filesystem::path& dir() const { return dir_; }
  // The entry `owl view FILE` opens first ("" for a folder).
  const std::string& default_entry() const { return default_entry_; }

  // The canonical path of rel under the root; throws HttpError 400/403/404.
  std::filesystem::path resolve(std::string_view rel) const;
  // Same for a path that came from a file (a MediaRef uri): may be absolute, but must still lie
  // under the root once symbolic links are followed.
  std::filesystem::path resolve_reference(const std::filesystem::path& p) const;
  // True when canonical path p may be served: the root folder or inside it (one file: the root
  // folder, the file, or an allowed one).
  bool contains(const std::filesystem::path& canonical) const;
  // p (canonical, inside the root) relative to the root, with '/' separators; "" for the root.
  std::string relative(const std::filesystem::path& canonical) const;

 private:
  bool under_dir(const std::filesystem::path& canonical) const;
  std::filesystem::path dir_;
  std::string default_entry_;
  std::vector<std::filesystem::path> allowed_;  // one file: the files served
};

}  // namespace d2e::view
