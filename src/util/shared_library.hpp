// Shared libraries opened when first needed (dlopen), for dependencies that are heavy to load at
// start-up and used by few commands: FFmpeg's libavformat/libavcodec (media), libpulse (capture's
// audio), libhdf5 (convert). The user of each keeps a table of function pointers filled once.
#pragma once

#include <string>

namespace d2e {

// dlopen(soname, RTLD_NOW | RTLD_GLOBAL); nullptr on failure with the loader's reason in *why.
void* open_shared_library(const std::string& soname, std::string* why);

// The address of `name` (a function or a variable) as the program sees it: the global scope's
// definition (the program's own copy of a variable it also uses), else handle's; nullptr if missing.
void* shared_library_symbol(void* handle, const char* name);

// The address of `name` in the program's global scope (the program and what it has loaded); nullptr
// when nothing defines it. For optional features of a library some builds have (openblas_set_num_threads).
void* global_symbol(const char* name);

}  // namespace d2e
