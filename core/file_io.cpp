#include "core/file_io.h"

#include <fcntl.h>
#include <sys/file.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <cstdlib>
#include <cstring>
#include <filesystem>

#include "core/check.h"

namespace omla {

namespace fs = std::filesystem;

bool read_file_if_exists(const std::string& path, std::vector<uint8_t>& out) {
  out.clear();
  int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) {
    OMLA_CHECK(errno == ENOENT, path, "cannot open file: " << std::strerror(errno));
    return false;
  }
  struct stat st {};
  if (::fstat(fd, &st) != 0) {
    int e = errno;
    ::close(fd);
    OMLA_FAIL(path, "cannot stat file: " << std::strerror(e));
  }
  out.resize(size_t(st.st_size));
  size_t got = 0;
  while (got < out.size()) {
    ssize_t n = ::read(fd, out.data() + got, out.size() - got);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) {
      int e = errno;
      ::close(fd);
      OMLA_FAIL(path, "short read: " << got << " of " << out.size() << " bytes"
                                     << (n < 0 ? std::string(": ") + std::strerror(e) : ""));
    }
    got += size_t(n);
  }
  ::close(fd);
  return true;
}

std::vector<uint8_t> read_file(const std::string& path) {
  std::vector<uint8_t> out;
  OMLA_CHECK(read_file_if_exists(path, out), path, "file not found");
  return out;
}

std::string read_text_file(const std::string& path) {
  auto bytes = read_file(path);
  return std::string(bytes.begin(), bytes.end());
}

void write_file_atomic(const std::string& path, const void* data, size_t size, bool sync) {
  static std::atomic<uint64_t> counter{0};
  std::string tmp = path + ".tmp." + std::to_string(::getpid()) + "." + std::to_string(counter++);
  int fd = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  OMLA_CHECK(fd >= 0, path, "cannot create file: " << std::strerror(errno));
  const uint8_t* p = static_cast<const uint8_t*>(data);
  size_t left = size;
  while (left > 0) {
    ssize_t n = ::write(fd, p, left);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) {
      int e = errno;
      ::close(fd);
      ::unlink(tmp.c_str());
      OMLA_FAIL(path, "write failed: " << std::strerror(e));
    }
    p += n;
    left -= size_t(n);
  }
  // fsync so a crash after the rename never exposes an empty file
  if ((sync && ::fsync(fd) != 0) || ::close(fd) != 0) {
    int e = errno;
    ::unlink(tmp.c_str());
    OMLA_FAIL(path, "cannot flush file: " << std::strerror(e));
  }
  if (::rename(tmp.c_str(), path.c_str()) != 0) {
    int e = errno;
    ::unlink(tmp.c_str());
    OMLA_FAIL(path, "cannot rename temporary file into place: " << std::strerror(e));
  }
}

void write_file_atomic(const std::string& path, const std::string& text, bool sync) {
  write_file_atomic(path, text.data(), text.size(), sync);
}

void sync_filesystem(const std::string& path) {
  // OMLA_NO_FSYNC=1: scratch data where a power cut may lose the last commits (a killed process never does)
  static const bool skip = [] {
    const char* v = std::getenv("OMLA_NO_FSYNC");
    return v && *v && std::string(v) != "0";
  }();
  if (skip) return;
  int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  OMLA_CHECK(fd >= 0, path, "cannot open for sync: " << std::strerror(errno));
  int rc = ::syncfs(fd);
  int e = errno;
  ::close(fd);
  OMLA_CHECK(rc == 0, path, "cannot flush file system: " << std::strerror(e));
}

void make_dirs(const std::string& path) {
  std::error_code ec;
  fs::create_directories(path, ec);
  OMLA_CHECK(!ec, path, "cannot create folder: " << ec.message());
}

void check_can_create(const std::string& path, const std::string& what) {
  OMLA_CHECK(!path.empty(), path, "cannot create " << what << ": the path is empty");
  // the nearest existing ancestor must be a folder we can write in
  std::error_code ec;
  fs::path p(path), up = fs::path(path).parent_path();
  while (!up.empty() && !fs::exists(up, ec)) up = up.parent_path();
  if (up.empty()) up = ".";
  OMLA_CHECK(fs::is_directory(up, ec), path,
             "cannot create " << what << ": " << up.string() << " is a file, not a folder");
  OMLA_CHECK(::access(up.c_str(), W_OK) == 0, path,
             "cannot create " << what << ": the folder " << up.string() << " is not writable (" << std::strerror(errno)
                              << ")");
  long max = ::pathconf(up.c_str(), _PC_NAME_MAX);
  if (max <= 0) max = 255;
  for (const auto& part : p)
    OMLA_CHECK(part.string().size() <= size_t(max), path,
               "cannot create " << what << ": a name in the path has " << part.string().size()
                                << " characters, the file system allows at most " << max);
}

bool path_exists(const std::string& path) {
  std::error_code ec;
  return fs::exists(path, ec);
}

uint64_t file_size(const std::string& path) {
  struct stat st {};
  OMLA_CHECK(::stat(path.c_str(), &st) == 0, path, "cannot stat file: " << std::strerror(errno));
  return uint64_t(st.st_size);
}

std::shared_ptr<MappedFile> MappedFile::open(const std::string& path) {
  int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) {
    OMLA_CHECK(errno == ENOENT, path, "cannot open file: " << std::strerror(errno));
    return nullptr;
  }
  struct stat st {};
  if (::fstat(fd, &st) != 0) {
    int e = errno;
    ::close(fd);
    OMLA_FAIL(path, "cannot stat file: " << std::strerror(e));
  }
  std::shared_ptr<MappedFile> m(new MappedFile());
  m->size_ = size_t(st.st_size);
  if (m->size_ > 0) {
    void* p = ::mmap(nullptr, m->size_, PROT_READ, MAP_PRIVATE, fd, 0);
    if (p == MAP_FAILED) {
      int e = errno;
      ::close(fd);
      OMLA_FAIL(path, "cannot map file: " << std::strerror(e));
    }
    m->data_ = static_cast<const uint8_t*>(p);
  }
  ::close(fd);
  return m;
}

MappedFile::~MappedFile() {
  if (data_) ::munmap(const_cast<uint8_t*>(data_), size_);
}

FileLock::FileLock(const std::string& path, const std::string& held, const std::string& subject) {
  fd_ = ::open(path.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0644);
  OMLA_CHECK(fd_ >= 0, path, "cannot open lock file: " << std::strerror(errno));
  if (::flock(fd_, LOCK_EX | LOCK_NB) != 0) {
    ::close(fd_);
    fd_ = -1;
    OMLA_FAIL(subject.empty() ? path : subject, held);
  }
}

FileLock::~FileLock() {
  if (fd_ >= 0) ::close(fd_);
}

}  // namespace omla
