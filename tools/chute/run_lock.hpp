// The lock on a run directory: one chute run (fresh or resumed) writes a directory at a time.
// Two runs writing one directory would mix or delete each other's files and both report success;
// with the lock the second is refused. An advisory flock(2) on `.chute.lock` in the directory,
// held for the run's lifetime and released by the kernel however the process ends (a crash or
// SIGKILL included), so a dead run's lock never blocks the run that replaces it.
#pragma once

#include <filesystem>

namespace dem {

class RunDirectoryLock {
 public:
  RunDirectoryLock() = default;
  // Takes the lock of `directory` (which must exist); throws std::invalid_argument naming the
  // holder's pid when another process holds it. Where the file system has no locks (flock fails
  // otherwise) it warns and goes on unlocked.
  explicit RunDirectoryLock(const std::filesystem::path& directory);
  // Creates `directory` when missing and takes its lock. A directory created here that holds
  // nothing but the lock when the lock is released (the run was refused or failed before writing
  // anything) is removed, so that a refused run leaves no run directory behind (parents that
  // create_directories made stay).
  static RunDirectoryLock creating(const std::filesystem::path& directory);
  RunDirectoryLock(RunDirectoryLock&& other) noexcept;
  RunDirectoryLock& operator=(RunDirectoryLock&& other) noexcept;
  RunDirectoryLock(const RunDirectoryLock&) = delete;
  RunDirectoryLock& operator=(const RunDirectoryLock&) = delete;
  ~RunDirectoryLock();

  static constexpr const char* k_file = ".chute.lock";

 private:
  void remove_if_left_empty() noexcept;

  int fd_ = -1;
  std::filesystem::path created_;  // the directory, when this lock created it
};

}  // namespace dem
