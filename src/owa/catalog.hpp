// Describing the message types for `owl messages list | show | validate`.
#pragma once

#include "owa/messages.hpp"

#include <cstdint>
#include <map>
#include <string>
#include <vector>

namespace d2e::owa {

struct PropertyInfo {
  std::string name;
  std::string type;  // "integer", "string | null", "array[integer]", "MediaRef | null", ...
  bool required = false;
  std::string description;
  std::string default_value;  // JSON text, empty if none
};

// Properties of a type, from its JSON schema, in declaration order.
std::vector<PropertyInfo> schema_properties(const TypeInfo& type);
// Schema "description" (the class docstring).
std::string schema_description(const TypeInfo& type);
// A typical message of the type, in the reference encoding.
std::string example_json(MessageType type);

// Checks every registered type (schema is a JSON object with properties and the
// class name as title, name round-trips through find_type, the example encodes
// and decodes to itself). Returns problems per type name (empty vector: valid).
std::map<std::string, std::vector<std::string>> validate_registry();

// Decodes every message of an OWAMcap file.
struct FileValidation {
  uint64_t messages = 0, valid = 0, invalid = 0, unknown_type = 0;
  std::map<std::string, uint64_t> invalid_per_topic;
  std::vector<std::string> errors;  // the first max_errors errors, with context
  std::vector<std::string> unknown_types;
};
FileValidation validate_file(const std::string& path, size_t max_errors = 20, bool allow_non_owa = false);

}  // namespace d2e::owa
