// An advisory lock between processes that share a cache file (the tuning cache, the peak
// cache): each reads the file, merges its own figures and writes it back, and without the lock
// two such read-merge-writes could interleave so that the second writer drops what the first
// wrote. flock(2) on a sibling PATH.lock file, held for the object's lifetime; the lock file is
// left in place (removing it would race with a process about to lock it). Not reentrant: the
// lock belongs to the object's open file, so a second FileLock on the same path, in the same
// process or another, waits for the first (threads are excluded as processes are).
// update_shared_file (below) is the read-merge-write that both caches run under it.
#pragma once

#include <functional>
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

// The read-merge-write of a cache file shared between processes (the tuning cache, the peak
// cache), in one place: makes the file's folder, holds the file's FileLock while `merge` reads
// the file and returns the new content, then puts that content in place atomically (a
// temporary named with this process's id, so that processes sharing the cache never write the
// same one). `merge` runs in any case, so that the caller's in-memory state is merged even where
// the cache cannot be written; the folder or file failing then throws waft::Error naming it
// (callers treat the cache as best effort). What `merge` throws propagates, nothing written.
void update_shared_file(const std::string& path, const std::function<std::string()>& merge);

}  // namespace waft
