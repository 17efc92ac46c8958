// Error types of the data library. Every error is a data::Error (a std::runtime_error);
// the subclasses say which side was wrong, mirroring the reference's exception classes:
//   InvalidInputError     - an event cannot be encoded (value out of range, bad field)
//   InvalidTokenError     - a token sequence is malformed (missing markers, wrong count, bad token)
//   UnsupportedTokenError - a well-formed token that names something the encoder does not know
#pragma once

#include <stdexcept>
#include <string>

namespace d2e::data {

struct Error : std::runtime_error {
  using std::runtime_error::runtime_error;
};
struct InvalidInputError : Error {
  using Error::Error;
};
struct InvalidTokenError : Error {
  using Error::Error;
};
struct UnsupportedTokenError : Error {
  using Error::Error;
};

}  // namespace d2e::data
