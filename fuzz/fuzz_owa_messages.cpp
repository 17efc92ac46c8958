// libFuzzer target: the OWA message decoders and the JSON pretty printer on
// arbitrary bytes. The first byte picks the message type. Properties checked:
// no crash or sanitizer report; a payload either decodes or throws owa::Error;
// whatever decodes re-encodes to JSON that decodes to the same value.
#include "owa/json.hpp"
#include "owa/messages.hpp"

#include <cstdint>
#include <cstdlib>
#include <string_view>

using namespace d2e;

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  if (size == 0) return 0;
  const auto& types = owa::message_types();
  const owa::TypeInfo& t = types[data[0] % types.size()];
  std::string_view json(reinterpret_cast<const char*>(data + 1), size - 1);
  try {
    owa::AnyMessage m = owa::decode(t.type, json);
    std::string again = owa::to_json(m);
    owa::AnyMessage m2 = owa::decode(t.type, again);
    if (!(m == m2) || owa::to_json(m2) != again) std::abort();
  } catch (const owa::Error&) {
  }
  try {
    std::string p = owa::json::pretty(json);
    owa::json::validate(p);
  } catch (const owa::Error&) {
  }
  return 0;
}
