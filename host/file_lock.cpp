#include "host/file_lock.hpp"

#include <fcntl.h>
#include <sys/file.h>
#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <filesystem>
#include <fstream>

#include "host/atomic_file.hpp"
#include "host/error.hpp"

namespace waft {

FileLock::FileLock(const std::string& path) : FileLock(path, true) {}

FileLock::FileLock(const std::string& path, bool wait) {
  const std::string lock_path = path + ".lock";
  // Read-only is enough for flock: a lock file another user created (0644) still opens.
  const int fd = ::open(lock_path.c_str(), O_RDONLY | O_CREAT | O_CLOEXEC, 0644);
  if (fd < 0) return;
  int rc;
  do rc = ::flock(fd, LOCK_EX | (wait ? 0 : LOCK_NB));
  while (rc != 0 && errno == EINTR);
  if (rc != 0) {
    ::close(fd);
    return;
  }
  fd_ = fd;
}

FileLock::~FileLock() {
  // Closing the descriptor releases the lock.
  if (fd_ >= 0) ::close(fd_);
}

void update_shared_file(const std::string& path, const std::function<std::string()>& merge) {
  const std::filesystem::path folder = std::filesystem::path(path).parent_path();
  std::error_code dir_error;
  if (!folder.empty()) std::filesystem::create_directories(folder, dir_error);
  const FileLock lock(path);
  const std::string content = merge();
  if (dir_error) throw Error(folder.string() + ": " + dir_error.message());
  // pid and a counter: neither two processes nor two threads (where the lock could not be
  // taken) write the same temporary.
  static std::atomic<unsigned> serial{0};
  const std::string suffix = "." + std::to_string(::getpid()) + "." + std::to_string(serial++);
  write_atomically(path, suffix, [&](const std::string& tmp) {
    std::ofstream o(tmp);
    o << content;
    if (!o) throw Error(tmp + ": cannot write");
  });
}

}  // namespace waft
