// Zarr v2 groups: a folder with .zgroup and optional .zattrs.
#pragma once

#include <nlohmann/json.hpp>
#include <string>

namespace omla::formats {

// Creates a group folder with .zgroup (and .zattrs when attrs is not null); keeps an existing one.
void create_group(const std::string& dir, const nlohmann::json& attrs = nullptr);
bool is_group(const std::string& dir);
bool is_array(const std::string& dir);
// Reads .zattrs (an empty object when missing); throws naming the file when it is not a JSON object.
nlohmann::json read_attrs(const std::string& dir);
// Writes .zattrs atomically.
void write_attrs(const std::string& dir, const nlohmann::json& attrs, bool sync = true);

}  // namespace omla::formats
