// Writes the seed corpus of the MCAP reader fuzzer: every variant of the MCAP
// conformance suite, written with d2e's writer (byte-exact to the suite's files,
// whose copies in ../shared are Git LFS pointers).
//   mcap_fuzz_seeds OUTDIR
#include "conformance_support.hpp"

#include <filesystem>
#include <fstream>
#include <iostream>

using namespace d2e;

int main(int argc, char** argv) {
  if (argc != 2) {
    std::cerr << "usage: mcap_fuzz_seeds OUTDIR\n";
    return 2;
  }
  try {
    std::filesystem::create_directories(argv[1]);
    size_t n = 0;
    for (const auto& v : conformance::load_all()) {
      mcap::ByteBuffer bytes = conformance::write_variant(v);
      std::ofstream f(std::filesystem::path(argv[1]) / (v.name + ".mcap"), std::ios::binary);
      f.write(reinterpret_cast<const char*>(bytes.data()), static_cast<std::streamsize>(bytes.size()));
      if (!f) throw std::runtime_error("cannot write into " + std::string(argv[1]));
      ++n;
    }
    std::cout << "mcap_fuzz_seeds: wrote " << n << " files to " << argv[1] << "\n";
    return 0;
  } catch (const std::exception& e) {
    std::cerr << "mcap_fuzz_seeds: " << e.what() << "\n";
    return 1;
  }
}
