// host/file_lock.hpp: the lock that the tuning and peak caches take around their
// read-merge-write is exclusive between processes and released with its object.
#include <sys/wait.h>
#include <unistd.h>

#include <filesystem>
#include <string>

#include "host/file_lock.hpp"
#include "tests/harness.hpp"

using namespace waft;
namespace fs = std::filesystem;

TEST_CASE("file lock: exclusive between processes, released with its object") {
  const fs::path dir = fs::temp_directory_path() / ("waft-lock-" + std::to_string(::getpid()));
  fs::create_directories(dir);
  const std::string file = (dir / "cache.json").string();

  int held[2], release[2];
  REQUIRE(::pipe(held) == 0);
  REQUIRE(::pipe(release) == 0);
  const pid_t child = ::fork();
  REQUIRE(child >= 0);
  if (child == 0) {
    // Only open, flock, read, write and _exit here: the parent may have driver threads.
    char c = 0;
    {
      FileLock lock(file);
      c = lock.locked() ? 'L' : 'N';
      if (::write(held[1], &c, 1) != 1) ::_exit(2);
      if (::read(release[0], &c, 1) != 1) ::_exit(3);
    }
    ::_exit(0);
  }
  char c = 0;
  REQUIRE(::read(held[0], &c, 1) == 1);
  CHECK(c == 'L');
  {
    // The child holds it: a second process cannot take it.
    FileLock attempt(file, false);
    CHECK_FALSE(attempt.locked());
  }
  c = 'r';
  REQUIRE(::write(release[1], &c, 1) == 1);
  int status = 0;
  REQUIRE(::waitpid(child, &status, 0) == child);
  CHECK(WIFEXITED(status));
  CHECK(WEXITSTATUS(status) == 0);
  {
    // Released when the child's object went: taken at once now, and held by this object only.
    FileLock first(file, false);
    CHECK(first.locked());
  }
  FileLock again(file, false);
  CHECK(again.locked());
  CHECK(fs::exists(file + ".lock"));
  for (int fd : {held[0], held[1], release[0], release[1]}) ::close(fd);
  fs::remove_all(dir);
}

TEST_CASE("file lock: a directory that cannot hold the lock file leaves it unlocked") {
  const FileLock lock("/nonexistent-waft-dir/cache.json", false);
  CHECK_FALSE(lock.locked());
}
