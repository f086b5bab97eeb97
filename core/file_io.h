// Whole-file reads, atomic writes and read-only mappings: the only way files are written for another step.
#pragma once

#include <cstddef>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

namespace omla {

// Reads a whole file; throws omla::Error naming the path if it cannot be read.
std::vector<uint8_t> read_file(const std::string& path);
std::string read_text_file(const std::string& path);
// Like read_file, but returns false (and leaves `out` empty) when the file does not exist.
bool read_file_if_exists(const std::string& path, std::vector<uint8_t>& out);

// Writes `size` bytes to `path` atomically: a temporary name in the same folder, fsync, rename.
// A reader sees either the old file or the whole new one, never a part. `sync = false` skips the
// fsync (still atomic against a killed process); call sync_filesystem before a commit point instead.
void write_file_atomic(const std::string& path, const void* data, size_t size, bool sync = true);
void write_file_atomic(const std::string& path, const std::string& text, bool sync = true);
// Flushes every pending write of the file system holding `path` to disk (syncfs).
void sync_filesystem(const std::string& path);

// Creates a folder and its parents; no error if it exists.
void make_dirs(const std::string& path);
// Checks that `path` can be created (or replaced): every name in it fits the file system, and its nearest
// existing ancestor is a folder. Throws omla::Error naming `path` and saying what (`what`, e.g. "the store")
// could not be created and why, before any work is done.
void check_can_create(const std::string& path, const std::string& what);
bool path_exists(const std::string& path);
uint64_t file_size(const std::string& path);

// A read-only memory mapping of a whole file (empty files map to a null view).
class MappedFile {
 public:
  static std::shared_ptr<MappedFile> open(const std::string& path);  // null when the file is missing
  ~MappedFile();
  const uint8_t* data() const { return data_; }
  size_t size() const { return size_; }

 private:
  MappedFile() = default;
  const uint8_t* data_ = nullptr;
  size_t size_ = 0;
};

// An exclusive advisory lock on a file (created if missing), held until destruction.
class FileLock {
 public:
  // Throws omla::Error naming `subject` (default: the lock file) with `held` when another process holds it.
  explicit FileLock(const std::string& path,
                    const std::string& held = "another process is writing to this store; wait for it to finish",
                    const std::string& subject = "");
  ~FileLock();
  FileLock(const FileLock&) = delete;
  FileLock& operator=(const FileLock&) = delete;

 private:
  int fd_ = -1;
};

}  // namespace omla
