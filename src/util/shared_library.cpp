#include "util/shared_library.hpp"

#include <dlfcn.h>

namespace d2e {

void* open_shared_library(const std::string& soname, std::string* why) {
  if (void* h = ::dlopen(soname.c_str(), RTLD_NOW | RTLD_GLOBAL)) return h;
  if (why) {
    const char* e = ::dlerror();
    *why = e ? e : "unknown error";
  }
  return nullptr;
}

void* shared_library_symbol(void* handle, const char* name) {
  if (!handle) return nullptr;
  // The global scope first: when the program itself also links the library and uses one of its
  // variables, the variable lives in the program (a copy relocation), and only the global lookup
  // finds that live copy; the library's own definition is then a stale one.
  if (void* p = global_symbol(name)) return p;
  return ::dlsym(handle, name);
}

void* global_symbol(const char* name) { return ::dlsym(RTLD_DEFAULT, name); }

}  // namespace d2e
