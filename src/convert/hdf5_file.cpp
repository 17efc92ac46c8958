#include "convert/hdf5_file.hpp"

#include "convert/errors.hpp"
#include "util/shared_library.hpp"

#include <filesystem>
#include <hdf5.h>
#include <mutex>
#include <system_error>

namespace d2e::convert::hdf5 {

// libhdf5 (~40 shared objects with its dependencies) is loaded when the first HDF5 file is opened,
// not at the start of every program that links d2e_convert (util/shared_library.hpp). The functions
// and the two type globals used here come from a table; the names below are macros over it, so a
// function missing from the table is an undefined symbol at link time.
namespace {

#define D2E_HDF5_FUNCTIONS(X)     \
  X(H5Dclose)                     \
  X(H5Dget_space)                 \
  X(H5Dget_type)                  \
  X(H5Dopen2)                     \
  X(H5Dread)                      \
  X(H5Eclear2)                    \
  X(H5Eset_auto2)                 \
  X(H5Ewalk2)                     \
  X(H5Fclose)                     \
  X(H5Fis_hdf5)                   \
  X(H5Fopen)                      \
  X(H5Lexists)                    \
  X(H5Literate)                   \
  X(H5Sclose)                     \
  X(H5Sget_simple_extent_dims)    \
  X(H5Sget_simple_extent_ndims)   \
  X(H5Sget_simple_extent_npoints) \
  X(H5Tclose)                     \
  X(H5Tget_class)                 \
  X(H5Tget_sign)                  \
  X(H5Tget_size)                  \
  X(H5check_version)              \
  X(H5open)

struct Hdf5Api {
#define D2E_HDF5_DECLARE(name) decltype(&::name) name = nullptr;
  D2E_HDF5_FUNCTIONS(D2E_HDF5_DECLARE)
#undef D2E_HDF5_DECLARE
  hid_t* native_double = nullptr;
  hid_t* native_uchar = nullptr;
};

const Hdf5Api& hdf5_api() {
  static const Hdf5Api api = [] {
    Hdf5Api a;
    std::string why;
    void* h = open_shared_library(D2E_HDF5_SONAME, &why);
    if (!h)
      throw Error(std::string("cannot load ") + D2E_HDF5_SONAME + " (" + why + "); install libhdf5 (scripts/setup.sh)",
                  "");
    auto sym = [&](const char* name) {
      void* p = shared_library_symbol(h, name);
      if (!p) throw Error(std::string("HDF5 symbol ") + name + " not found in " + D2E_HDF5_SONAME, "");
      return p;
    };
#define D2E_HDF5_LOAD(name) a.name = reinterpret_cast<decltype(a.name)>(sym(#name));
    D2E_HDF5_FUNCTIONS(D2E_HDF5_LOAD)
#undef D2E_HDF5_LOAD
    a.native_double = static_cast<hid_t*>(sym("H5T_NATIVE_DOUBLE_g"));
    a.native_uchar = static_cast<hid_t*>(sym("H5T_NATIVE_UCHAR_g"));
    return a;
  }();
  return api;
}

}  // namespace

#define H5Dclose (hdf5_api().H5Dclose)
#define H5Dget_space (hdf5_api().H5Dget_space)
#define H5Dget_type (hdf5_api().H5Dget_type)
#define H5Dopen2 (hdf5_api().H5Dopen2)
#define H5Dread (hdf5_api().H5Dread)
#define H5Eclear2 (hdf5_api().H5Eclear2)
#define H5Eset_auto2 (hdf5_api().H5Eset_auto2)
#define H5Ewalk2 (hdf5_api().H5Ewalk2)
#define H5Fclose (hdf5_api().H5Fclose)
#define H5Fis_hdf5 (hdf5_api().H5Fis_hdf5)
#define H5Fopen (hdf5_api().H5Fopen)
#define H5Lexists (hdf5_api().H5Lexists)
#define H5Literate (hdf5_api().H5Literate)
#define H5Sclose (hdf5_api().H5Sclose)
#define H5Sget_simple_extent_dims (hdf5_api().H5Sget_simple_extent_dims)
#define H5Sget_simple_extent_ndims (hdf5_api().H5Sget_simple_extent_ndims)
#define H5Sget_simple_extent_npoints (hdf5_api().H5Sget_simple_extent_npoints)
#define H5Tclose (hdf5_api().H5Tclose)
#define H5Tget_class (hdf5_api().H5Tget_class)
#define H5Tget_sign (hdf5_api().H5Tget_sign)
#define H5Tget_size (hdf5_api().H5Tget_size)
#define H5check_version (hdf5_api().H5check_version)
#define H5open (hdf5_api().H5open)
#define H5T_NATIVE_DOUBLE_g (*hdf5_api().native_double)
#define H5T_NATIVE_UCHAR_g (*hdf5_api().native_uchar)

static_assert(sizeof(hid_t) == sizeof(int64_t), "hid_t is int64_t from HDF5 1.10 on");

namespace {

void quiet() {
  static std::once_flag once;
  std::call_once(once, [] { H5Eset_auto2(H5E_DEFAULT, nullptr, nullptr); });
}

herr_t collect(unsigned n, const H5E_error2_t* e, void* data) {
  auto* out = static_cast<std::string*>(data);
  if (!e->desc || !*e->desc) return 0;
  std::string d = e->desc;
  if (out->find(d) != std::string::npos) return 0;
  if (!out->empty()) *out += n == 0 ? "; " : " <- ";
  *out += d;
  return 0;
}

// RAII for the hid_t handles of one call.
struct Handle {
  hid_t id = -1;
  herr_t (*close)(hid_t) = nullptr;
  Handle(hid_t i, herr_t (*c)(hid_t)) : id(i), close(c) {}
  ~Handle() {
    if (id >= 0 && close) close(id);
  }
  Handle(const Handle&) = delete;
  Handle& operator=(const Handle&) = delete;
};

}  // namespace

std::string take_error_stack() {
  std::string out;
  H5Ewalk2(H5E_DEFAULT, H5E_WALK_UPWARD, collect, &out);
  H5Eclear2(H5E_DEFAULT);
  return out.empty() ? "libhdf5 gave no reason" : out;
}

std::string DatasetInfo::type_text() const {
  std::string bits = std::to_string(element_size * 8);
  switch (element) {
    case ElementClass::Integer: return (is_signed ? "int" : "uint") + bits;
    case ElementClass::Float: return "float" + bits;
    case ElementClass::Other: return "non-numeric (" + bits + "-bit)";
  }
  return "?";
}

std::string DatasetInfo::shape_text() const {
  std::string s = "(";
  for (size_t i = 0; i < dims.size(); ++i) s += (i ? ", " : "") + std::to_string(dims[i]);
  if (dims.size() == 1) s += ",";
  return s + ")";
}

File::File(const std::string& path) : path_(path) {
  quiet();
  std::error_code ec;
  if (!std::filesystem::exists(path, ec)) throw Error("no such file", path);
  if (!std::filesystem::is_regular_file(path, ec)) throw Error("not a regular file", path);
  htri_t is = H5Fis_hdf5(path.c_str());
  if (is == 0) {
    H5Eclear2(H5E_DEFAULT);
    throw Error("not an HDF5 file (no HDF5 signature)", path);
  }
  hid_t f = H5Fopen(path.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT);
  if (f < 0) {
    std::string why = take_error_stack();
    if (why.find("truncated file") != std::string::npos)
      throw Error("truncated HDF5 file (it ends before the size its superblock records): " + why, path);
    throw Error("cannot open the HDF5 file: " + why, path);
  }
  id_ = f;
}

File::~File() {
  if (id_ >= 0) H5Fclose(id_);
}

std::vector<std::string> File::root_names() const {
  std::vector<std::string> names;
  auto cb = [](hid_t, const char* name, const H5L_info_t*, void* data) -> herr_t {
    static_cast<std::vector<std::string>*>(data)->push_back(name);
    return 0;
  };
  hsize_t idx = 0;
  if (H5Literate(id_, H5_INDEX_NAME, H5_ITER_NATIVE, &idx, cb, &names) < 0)
    throw Error("cannot list the root group: " + take_error_stack(), path_);
  return names;
}

bool File::exists(const std::string& name) const {
  htri_t r = H5Lexists(id_, name.c_str(), H5P_DEFAULT);
  if (r < 0) {
    H5Eclear2(H5E_DEFAULT);
    return false;
  }
  return r > 0;
}

DatasetInfo File::info(const std::string& name) const {
  if (!exists(name)) throw Error("dataset '" + name + "' is missing", path_);
  Handle ds(H5Dopen2(id_, name.c_str(), H5P_DEFAULT), H5Dclose);
  if (ds.id < 0) throw Error("'" + name + "' is not a readable dataset: " + take_error_stack(), path_);
  Handle space(H5Dget_space(ds.id), H5Sclose);
  Handle type(H5Dget_type(ds.id), H5Tclose);
  if (space.id < 0 || type.id < 0) throw Error("dataset '" + name + "': " + take_error_stack(), path_);
  DatasetInfo info;
  int nd = H5Sget_simple_extent_ndims(space.id);
  if (nd < 0) throw Error("dataset '" + name + "': not a simple dataspace", path_);
  std::vector<hsize_t> dims(static_cast<size_t>(nd));
  if (nd > 0) H5Sget_simple_extent_dims(space.id, dims.data(), nullptr);
  info.dims.assign(dims.begin(), dims.end());
  switch (H5Tget_class(type.id)) {
    case H5T_INTEGER:
      info.element = ElementClass::Integer;
      info.is_signed = H5Tget_sign(type.id) == H5T_SGN_2;
      break;
    case H5T_FLOAT:
      info.element = ElementClass::Float;
      info.is_signed = true;
      break;
    default: info.element = ElementClass::Other;
  }
  info.element_size = H5Tget_size(type.id);
  return info;
}

namespace {

template <class T>
void read_as(hid_t file, const std::string& path, const std::string& name, hid_t mem_type, std::vector<T>& out) {
  Handle ds(H5Dopen2(file, name.c_str(), H5P_DEFAULT), H5Dclose);
  if (ds.id < 0) throw Error("'" + name + "' is not a readable dataset: " + take_error_stack(), path);
  Handle space(H5Dget_space(ds.id), H5Sclose);
  hssize_t n = space.id < 0 ? -1 : H5Sget_simple_extent_npoints(space.id);
  if (n < 0) throw Error("dataset '" + name + "': " + take_error_stack(), path);
  out.resize(static_cast<size_t>(n));
  if (n > 0 && H5Dread(ds.id, mem_type, H5S_ALL, H5S_ALL, H5P_DEFAULT, out.data()) < 0)
    throw Error("cannot read dataset '" + name + "': " + take_error_stack(), path);
}

}  // namespace

void File::read_u8(const std::string& name, std::vector<uint8_t>& out) const {
  read_as(id_, path_, name, H5T_NATIVE_UCHAR, out);
}

void File::read_f64(const std::string& name, std::vector<double>& out) const {
  read_as(id_, path_, name, H5T_NATIVE_DOUBLE, out);
}

}  // namespace d2e::convert::hdf5
