#include "io/atomic_file.hpp"

#include <fcntl.h>
#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <string>
#include <system_error>

namespace dem {
namespace {

// Takes errno by value and builds the message only inside, so that no allocation can change errno
// between the failing call and the moment it is read.
[[noreturn]] void fail(int error, const std::filesystem::path& target, const char* step,
                       const std::filesystem::path& subject = {}) {
  std::string what = "cannot write " + target.string() + ": " + step;
  if (!subject.empty()) what += " " + subject.string();
  throw std::system_error(error, std::generic_category(), what);
}

// The temporary file until it is renamed: closed and removed if anything fails first.
class TemporaryFile {
 public:
  explicit TemporaryFile(const std::filesystem::path& target) : target_(target) {
    // pid and a counter make the name unique among live writers; O_EXCL skips a name that a
    // killed writer of the same pid left behind. Mode 0666 lets the umask decide, as for any file.
    static std::atomic<unsigned> counter{0};
    do {
      path_ = target;
      path_ += ".tmp." + std::to_string(::getpid()) + "." + std::to_string(counter++);
      fd_ = ::open(path_.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC, 0666);
    } while (fd_ < 0 && errno == EEXIST);
    if (fd_ < 0) fail(errno, target_, "cannot create the temporary file", path_);
  }
  TemporaryFile(const TemporaryFile&) = delete;
  TemporaryFile& operator=(const TemporaryFile&) = delete;
  ~TemporaryFile() {
    if (fd_ >= 0) ::close(fd_);
    if (!renamed_) ::unlink(path_.c_str());
  }

  void write_all(std::string_view bytes) {
    while (!bytes.empty()) {
      const ssize_t n = ::write(fd_, bytes.data(), bytes.size());
      if (n < 0 && errno == EINTR) continue;
      if (n < 0) fail(errno, target_, "writing failed on", path_);
      bytes.remove_prefix(static_cast<std::size_t>(n));
    }
  }

  void sync_and_close() {
    if (::fsync(fd_) != 0) fail(errno, target_, "fsync failed on", path_);
    const int fd = fd_;
    fd_ = -1;
    // close() can report a deferred write error (NFS), so it is checked like a write.
    if (::close(fd) != 0) fail(errno, target_, "close failed on", path_);
  }

  void rename_over_target() {
    if (::rename(path_.c_str(), target_.c_str()) != 0) fail(errno, target_, "rename over it failed from", path_);
    renamed_ = true;
  }

 private:
  std::filesystem::path target_, path_;
  int fd_ = -1;
  bool renamed_ = false;
};

// After the rename the new file is in place; this makes the rename itself durable.
void sync_directory(const std::filesystem::path& target) {
  const std::filesystem::path dir = target.has_parent_path() ? target.parent_path() : std::filesystem::path(".");
  const int fd = ::open(dir.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
  if (fd < 0) fail(errno, target, "renamed into place, but cannot open its directory to fsync it:", dir);
  const int synced = ::fsync(fd);
  const int error = errno;
  ::close(fd);
  if (synced != 0) fail(error, target, "renamed into place, but the fsync of its directory failed:", dir);
}

}  // namespace

void write_file_atomically(const std::filesystem::path& target, std::string_view bytes) {
  TemporaryFile temporary(target);
  temporary.write_all(bytes);
  temporary.sync_and_close();
  temporary.rename_over_target();
  sync_directory(target);
}

}  // namespace dem
