// host/file_lock.hpp: the lock that the tuning and peak caches take around their
// read-merge-write is exclusive between processes and released with its object; the tuning
// cache's lookups do not wait while another process holds it.
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <filesystem>
#include <future>
#include <string>
#include <thread>

#include "host/device.hpp"
#include "host/file_lock.hpp"
#include "host/tuning_db.hpp"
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
  // Makes the pipes and forks; true in the child, false in the parent, each with the other's
  // pipe ends closed.
  bool start() {
    REQUIRE(::pipe(to_child) == 0);
    REQUIRE(::pipe(from_child) == 0);
    pid = ::fork();
    REQUIRE(pid >= 0);
    close_other_ends(pid == 0);
    return pid == 0;
  }
  // Waits for the child's exit; true when it exited with status 0.
  bool exited_cleanly() {
    int status = 0;
    const bool reaped = ::waitpid(pid, &status, 0) == pid;
    pid = -1;
    return reaped && WIFEXITED(status) && WEXITSTATUS(status) == 0;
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
  if (child.start()) {
    // Only FileLock (open, flock, close and its path string), read, write and _exit here: the
    // parent may have driver threads.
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
  CHECK(child.exited_cleanly());
  fs::remove_all(dir);
}

TEST_CASE("file lock: a directory that cannot hold the lock file leaves it unlocked") {
  const FileLock lock("/nonexistent-waft-dir/cache.json", false);
  CHECK_FALSE(lock.locked());
}

TEST_CASE("file lock: the tuning cache's lookups do not wait while another process holds it") {
  // TuningDb::store waits for the file's lock with its own mutex free, so that find() in this
  // process's other threads (graph builds) answers meanwhile; with the mutex held, find() would
  // wait as long as the other process keeps the file.
  const fs::path dir = fs::temp_directory_path() / ("waft-lock-db-" + std::to_string(::getpid()));
  fs::remove_all(dir);
  DeviceInfo info;
  info.name = "a device no committed table names";
  info.platform_name = "test";
  info.driver_version = "1";
  TuningDb db(info, dir.string());
  db.store("gemm", "n=1 k=1", {{"rows", 1}, {"col_vectors", 1}});
  const std::string file = db.path();
  REQUIRE_FALSE(file.empty());

  Child child;
  if (child.start()) {  // as above: FileLock, read, write and _exit only
    char c = 0;
    {
      FileLock lock(file);
      c = lock.locked() ? 'L' : 'N';
      if (::write(child.from_child[1], &c, 1) != 1) ::_exit(2);
      if (::read(child.to_child[0], &c, 1) != 1) ::_exit(3);
    }
    ::_exit(0);
  }
  REQUIRE(child.receive() == 'L');
  // A store in another thread waits for the child's lock (300 ms to get there: a writer slower
  // than that would let a broken store pass, never fail a correct one) ...
  std::thread writer([&] { db.store("gemm", "n=2 k=2", {{"rows", 2}, {"col_vectors", 1}}); });
  std::this_thread::sleep_for(std::chrono::milliseconds(300));
  // ... and a lookup meanwhile answers at once.
  auto lookup =
      std::async(std::launch::async, [&] { return db.find("gemm", "n=1 k=1").has_value(); });
  const bool answered = lookup.wait_for(std::chrono::seconds(5)) == std::future_status::ready;
  CHECK(answered);
  // The child lets go and the store goes on. CHECK, not REQUIRE: the writer must be joined.
  CHECK(child.send('r'));
  writer.join();
  CHECK(lookup.get());
  CHECK(db.find("gemm", "n=2 k=2").has_value());
  CHECK(child.exited_cleanly());
  fs::remove_all(dir);
}
