// An advisory lock between processes that share a cache file (the tuning cache, the peak
// cache): each reads the file, merges its own figures and writes it back, and without the lock
// two such read-merge-writes could interleave so that the second writer drops what the first
// wrote. flock(2) on a sibling PATH.lock file, held for the object's lifetime; the lock file is
// left in place (removing it would race with a process about to lock it). Not reentrant: the
// lock belongs to the object's open file, so a second FileLock on the same path, in the same
// process or another, waits for the first (threads are excluded as processes are).
#pragma once

#include <string>

namespace waft {

class FileLock {
 public:
  // Blocks until the lock is held. A lock file that cannot be created or locked (a read-only
  // cache directory) leaves the object unlocked: callers treat the cache as best effort.
  explicit FileLock(const std::string& path);
  // Takes the lock only if no other process holds it (locked() says which).
  FileLock(const std::string& path, bool wait);
  ~FileLock();
  FileLock(const FileLock&) = delete;
  FileLock& operator=(const FileLock&) = delete;

  bool locked() const { return fd_ >= 0; }

 private:
  int fd_ = -1;
};

}  // namespace waft
