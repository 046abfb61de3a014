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

namespace {

// A forked child and the two pipes to it: on every way out of the test (a failed REQUIRE too)
// the parent's ends are closed, so that a child waiting on them reads EOF and exits, and the
// child is reaped.
struct Child {
  int to_child[2] = {-1, -1}, from_child[2] = {-1, -1};
  pid_t pid = -1;
  ~Child() {
    for (int fd : {to_child[1], from_child[0]})
      if (fd >= 0) ::close(fd);
    if (pid > 0) ::waitpid(pid, nullptr, 0);
  }
  // The child's end of each pipe is closed in the parent, the parent's in the child.
  void close_other_ends(bool in_child) {
    ::close(in_child ? to_child[1] : to_child[0]);
    ::close(in_child ? from_child[0] : from_child[1]);
    (in_child ? to_child[1] : to_child[0]) = -1;
    (in_child ? from_child[0] : from_child[1]) = -1;
  }
  char receive() {
    char c = 0;
    return ::read(from_child[0], &c, 1) == 1 ? c : 0;
  }
  bool send(char c) { return ::write(to_child[1], &c, 1) == 1; }
};

}  // namespace

TEST_CASE("file lock: exclusive between processes, released with its object") {
  const fs::path dir = fs::temp_directory_path() / ("waft-lock-" + std::to_string(::getpid()));
  fs::create_directories(dir);
  const std::string file = (dir / "cache.json").string();

  Child child;
  REQUIRE(::pipe(child.to_child) == 0);
  REQUIRE(::pipe(child.from_child) == 0);
  child.pid = ::fork();
  REQUIRE(child.pid >= 0);
  if (child.pid == 0) {
    // Only FileLock (open, flock, close and its path string), read, write and _exit here: the
    // parent may have driver threads.
    child.close_other_ends(true);
    const auto say = [&](char c) {
      if (::write(child.from_child[1], &c, 1) != 1) ::_exit(2);
    };
    const auto wait_for_parent = [&] {
      char c = 0;
      if (::read(child.to_child[0], &c, 1) != 1) ::_exit(3);
    };
    {
      FileLock lock(file);
      say(lock.locked() ? 'L' : 'N');
      wait_for_parent();
    }
    say('U');  // the object is gone, the process still alive
    wait_for_parent();
    ::_exit(0);
  }
  child.close_other_ends(false);
  REQUIRE(child.receive() == 'L');
  {
    // The child holds it: this process cannot take it.
    FileLock attempt(file, false);
    CHECK_FALSE(attempt.locked());
  }
  REQUIRE(child.send('r'));
  REQUIRE(child.receive() == 'U');
  {
    // Released with the child's object, while the child still runs.
    FileLock first(file, false);
    CHECK(first.locked());
    // Not reentrant: a second object, here in the same process, waits for the first.
    CHECK_FALSE(FileLock(file, false).locked());
  }
  FileLock again(file, false);
  CHECK(again.locked());
  CHECK(fs::exists(file + ".lock"));
  REQUIRE(child.send('x'));
  int status = 0;
  REQUIRE(::waitpid(child.pid, &status, 0) == child.pid);
  child.pid = -1;
  CHECK(WIFEXITED(status));
  CHECK(WEXITSTATUS(status) == 0);
  fs::remove_all(dir);
}

TEST_CASE("file lock: a directory that cannot hold the lock file leaves it unlocked") {
  const FileLock lock("/nonexistent-waft-dir/cache.json", false);
  CHECK_FALSE(lock.locked());
}
