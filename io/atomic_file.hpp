// Replacing a file so that a crash at any moment leaves either the old contents or the new, never
// a mixture: write a temporary file beside the target, fsync it, rename it over the target, fsync
// the directory (POSIX rename within one directory is atomic; the directory fsync makes the rename
// itself survive a power cut).
#pragma once

#include <filesystem>
#include <string_view>

namespace dem {

// Writes `bytes` to `target`, replacing any file there. On failure throws std::system_error naming
// the target, the step that failed and the OS error; the target is then untouched and the temporary
// file removed. A process killed mid-write leaves its temporary "<target>.tmp.<pid>.<n>" behind
// (safe to delete); the target is still the old file.
void write_file_atomically(const std::filesystem::path& target, std::string_view bytes);

}  // namespace dem
