#include "formats/zarr_group.h"

#include "core/check.h"
#include "core/file_io.h"

namespace omla::formats {

void create_group(const std::string& dir, const nlohmann::json& attrs) {
  make_dirs(dir);
  if (!path_exists(dir + "/.zgroup")) write_file_atomic(dir + "/.zgroup", std::string("{\n    \"zarr_format\": 2\n}"));
  if (!attrs.is_null()) write_attrs(dir, attrs);
}

bool is_group(const std::string& dir) { return path_exists(dir + "/.zgroup"); }
bool is_array(const std::string& dir) { return path_exists(dir + "/.zarray"); }

nlohmann::json read_attrs(const std::string& dir) {
  std::string path = dir + "/.zattrs";
  std::vector<uint8_t> bytes;
  if (!read_file_if_exists(path, bytes)) return nlohmann::json::object();
  auto j = nlohmann::json::parse(bytes.begin(), bytes.end(), nullptr, false);
  OMLA_CHECK(!j.is_discarded() && j.is_object(), path, "attributes are not a JSON object");
  return j;
}

void write_attrs(const std::string& dir, const nlohmann::json& attrs, bool sync) {
  std::string text;
  try {
    text = attrs.dump(2);
  } catch (const nlohmann::json::type_error& e) {
    OMLA_FAIL(dir + "/.zattrs",
              "cannot write the attributes: a text in them (a file name?) is not valid UTF-8 (" << e.what() << ")");
  }
  write_file_atomic(dir + "/.zattrs", text, sync);
}

}  // namespace omla::formats
