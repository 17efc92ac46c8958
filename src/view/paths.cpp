#include "view/paths.hpp"

#include "view/errors.hpp"

#include <algorithm>

namespace fs = std::filesystem;

namespace d2e::view {

Root::Root(const fs::path& root) {
  std::error_code ec;
  fs::path c = fs::canonical(root, ec);
  if (ec) throw d2e::Error("cannot open: " + ec.message(), root.string());
  if (fs::is_regular_file(c)) {
    default_entry_ = c.filename().string();
    allowed_.push_back(c);
    c = c.parent_path();
  } else if (!fs::is_directory(c)) {
    throw d2e::Error("not a folder or a regular file", root.string());
  }
  dir_ = c;
}

void Root::allow(const fs::path& canonical) {
  if (single_file() && under_dir(canonical)) allowed_.push_back(canonical);
}

bool Root::under_dir(const fs::path& canonical) const {
  auto r = dir_.begin(), p = canonical.begin();
  for (; r != dir_.end(); ++r, ++p)
    if (p == canonical.end() || *r != *p) return false;
  return true;
}

bool Root::contains(const fs::path& canonical) const {
  if (!single_file()) return under_dir(canonical);
  return canonical == dir_ || std::find(allowed_.begin(), allowed_.end(), canonical) != allowed_.end();
}

std::string Root::relative(const fs::path& canonical) const {
  if (canonical == dir_) return "";
  return canonical.lexically_relative(dir_).generic_string();
}

fs::path Root::resolve(std::string_view rel) const {
  if (rel.find('\0') != std::string_view::npos) throw HttpError(400, "path holds a NUL byte");
  if (!rel.empty() && (rel.front() == '/' || rel.front() == '\\'))
    throw HttpError(403, "absolute paths are not served: " + std::string(rel));
  fs::path p(rel);
  for (const auto& part : p)
    if (part == "..") throw HttpError(403, "'..' is not allowed in a path: " + std::string(rel));
  std::error_code ec;
  fs::path c = fs::canonical(dir_ / p, ec);
  if (ec) throw HttpError(404, "no such file: " + std::string(rel));
  if (!contains(c)) {
    if (single_file() && under_dir(c))
      throw HttpError(403, "not served: owl view was given one file (" + default_entry_ +
                               "), and serves only it and its video: " + std::string(rel));
    throw HttpError(403, "leads outside the served folder: " + std::string(rel));
  }
  return c;
}

fs::path Root::resolve_reference(const fs::path& p) const {
  std::error_code ec;
  fs::path c = fs::canonical(p, ec);
  if (ec) throw HttpError(404, "no such file: " + p.string());
  if (!contains(c)) throw HttpError(403, "referenced file lies outside the served folder: " + p.string());
  return c;
}

}  // namespace d2e::view
