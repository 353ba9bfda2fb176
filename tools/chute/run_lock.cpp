#include "tools/chute/run_lock.hpp"

#include <fcntl.h>
#include <sys/file.h>
#include <unistd.h>

#include <cerrno>
#include <cstdio>
#include <cstring>
#include <stdexcept>
#include <string>
#include <utility>

namespace dem {
namespace {

// The pid a lock holder wrote into the file ("unknown" when unreadable).
std::string holder_of(int fd) {
  char text[32] = {};
  const ssize_t n = ::pread(fd, text, sizeof text - 1, 0);
  if (n <= 0) return "unknown";
  std::string pid(text, static_cast<std::size_t>(n));
  while (!pid.empty() && (pid.back() == '\n' || pid.back() == ' ')) pid.pop_back();
  return pid.empty() ? "unknown" : pid;
}

}  // namespace

RunDirectoryLock::RunDirectoryLock(const std::filesystem::path& directory) {
  const std::filesystem::path file = directory / k_file;
  fd_ = ::open(file.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0644);
  if (fd_ < 0)
    throw std::invalid_argument("cannot open the run directory's lock " + file.string() + ": " + std::strerror(errno));
  if (::flock(fd_, LOCK_EX | LOCK_NB) != 0) {
    const int error = errno;
    if (error == EWOULDBLOCK) {
      const std::string pid = holder_of(fd_);
      ::close(fd_);
      fd_ = -1;
      throw std::invalid_argument("output directory " + directory.string() + " is in use by another chute run (pid " +
                                  pid + "); wait for it to end or choose another output.directory");
    }
    std::fprintf(stderr, "chute: warning: cannot lock %s (%s); going on without the lock\n", file.c_str(),
                 std::strerror(error));
    ::close(fd_);
    fd_ = -1;
    return;
  }
  const std::string pid = std::to_string(::getpid()) + "\n";
  if (::ftruncate(fd_, 0) != 0 || ::pwrite(fd_, pid.data(), pid.size(), 0) != static_cast<ssize_t>(pid.size()))
    std::fprintf(stderr, "chute: warning: cannot write the pid into %s\n", file.c_str());
}

RunDirectoryLock RunDirectoryLock::creating(const std::filesystem::path& directory) {
  const bool missing = !std::filesystem::exists(directory);
  std::filesystem::create_directories(directory);
  RunDirectoryLock lock(directory);
  if (missing) lock.created_ = directory;
  return lock;
}

RunDirectoryLock::RunDirectoryLock(RunDirectoryLock&& other) noexcept
    : fd_(std::exchange(other.fd_, -1)), created_(std::exchange(other.created_, {})) {}

RunDirectoryLock& RunDirectoryLock::operator=(RunDirectoryLock&& other) noexcept {
  if (this != &other) {
    remove_if_left_empty();
    if (fd_ >= 0) ::close(fd_);
    fd_ = std::exchange(other.fd_, -1);
    created_ = std::exchange(other.created_, {});
  }
  return *this;
}

RunDirectoryLock::~RunDirectoryLock() {
  remove_if_left_empty();      // while the lock is held: no other run can have taken the directory
  if (fd_ >= 0) ::close(fd_);  // closing releases the flock
}

void RunDirectoryLock::remove_if_left_empty() noexcept {
  if (created_.empty()) return;
  std::error_code error;
  std::filesystem::directory_iterator entry(created_, error), end;
  for (; !error && entry != end; entry.increment(error))
    if (entry->path().filename() != k_file) return;
  if (error) return;
  std::filesystem::remove(created_ / k_file, error);
  std::filesystem::remove(created_, error);
}

}  // namespace dem
