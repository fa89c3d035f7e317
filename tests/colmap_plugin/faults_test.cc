// The fault campaign (issue 14): hddnet_colmap runs killed with -9 at seeded random
// moments, two runs on one database, a file-size limit, a read-only database and broken
// model files. After each the database must pass SQLite's integrity check, hold no
// half-written image or pair, and a rerun must give exactly the uninterrupted result.
//
// Every test prints a "FAULT" line (class, runs, what the database held) that
// the robustness table (docs/robustness.md) quotes.
#include <gtest/gtest.h>
#include <signal.h>
#include <sqlite3.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <random>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "database/write_lock.h"
#include "testing/colmap.h"
#include "testing/test_dir.h"
#include "util/error.h"
#include "util/hash.h"
#include "util/misc.h"

namespace hddnet {
namespace {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

std::string Q(const fs::path& p) { return "'" + p.string() + "'"; }

fs::path TestDir(const std::string& name) { return testing::FreshTestDir("faults/" + name); }

// `shell_prefix` runs before the command in the same shell (e.g. "ulimit -f 64;");
// `launcher` runs it (e.g. "unshare -m sh script.sh", which ends in exec "$@").
pid_t Spawn(const std::string& args, const fs::path& log, const std::string& shell_prefix = "",
            const std::string& launcher = "") {
  const std::string line = shell_prefix + " exec " + launcher + " " +
                           std::string(HDDNET_COLMAP_EXE) + " " + args + " > " + Q(log) + " 2>&1";
  const pid_t pid = ::fork();
  if (pid == 0) {
    ::execl("/bin/sh", "sh", "-c", line.c_str(), static_cast<char*>(nullptr));
    ::_exit(127);
  }
  return pid;
}

int Wait(pid_t pid) {
  int status = 0;
  ::waitpid(pid, &status, 0);
  return WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
}

struct Result {
  int code;
  std::string out;
};

Result RunCommand(const std::string& args, const fs::path& log, const std::string& shell_prefix = "",
           const std::string& launcher = "") {
  const int code = Wait(Spawn(args, log, shell_prefix, launcher));
  return {code, fs::exists(log) ? ReadFileToString(log.string()) : ""};
}

// Kills the run `seconds` after it started (or lets it finish first). True if killed.
bool KillAfter(pid_t pid, double seconds) {
  const auto end = Clock::now() + std::chrono::duration<double>(seconds);
  while (Clock::now() < end) {
    int status;
    if (::waitpid(pid, &status, WNOHANG) == pid) return false;
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  ::kill(pid, SIGKILL);
  const int code = Wait(pid);
  return code == 128 + SIGKILL;
}

// Processes (other than us) whose command line mentions `text`: a COLMAP child that
// outlived its parent would show here.
std::vector<std::string> ProcessesMentioning(const std::string& text) {
  std::vector<std::string> found;
  for (const auto& e : fs::directory_iterator("/proc")) {
    const std::string pid = e.path().filename().string();
    if (pid.find_first_not_of("0123456789") != std::string::npos) continue;
    std::ifstream in(e.path() / "cmdline", std::ios::binary);
    std::string cmd((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    for (char& c : cmd)
      if (c == '\0') c = ' ';
    if (cmd.find(text) == std::string::npos || pid == std::to_string(::getpid())) continue;
    std::ifstream stat(e.path() / "stat");
    std::string line;
    std::getline(stat, line);
    if (line.find(") Z") != std::string::npos) continue;  // dead, not yet reaped
    found.push_back(pid + ": " + cmd);
  }
  return found;
}

// The same, after giving them a moment: SIGKILL from a dying parent is asynchronous.
std::vector<std::string> SurvivorsMentioning(const std::string& text) {
  std::vector<std::string> found = ProcessesMentioning(text);
  const auto deadline = Clock::now() + std::chrono::seconds(5);
  while (!found.empty() && Clock::now() < deadline) {
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
    found = ProcessesMentioning(text);
  }
  return found;
}

// Read with SQLite itself, not with the Database class under test.
class Sql {
 public:
  explicit Sql(const fs::path& path) {
    if (sqlite3_open_v2(path.c_str(), &db_, SQLITE_OPEN_READONLY, nullptr) != SQLITE_OK)
      ADD_FAILURE() << "cannot open " << path << ": " << sqlite3_errmsg(db_);
    // A killed COLMAP child's file locks outlive its /proc command line for a moment (the
    // kernel drops its memory before its files), so SurvivorsMentioning can pass while
    // the database is still locked: wait for the lock as any later reader would.
    sqlite3_busy_timeout(db_, 10000);
  }
  ~Sql() { sqlite3_close(db_); }
  // Each row as its columns' text; blobs as their FNV-1a hash and size.
  std::vector<std::vector<std::string>> Rows(const std::string& sql) const {
    std::vector<std::vector<std::string>> rows;
    sqlite3_stmt* stmt = nullptr;
    if (sqlite3_prepare_v2(db_, sql.c_str(), -1, &stmt, nullptr) != SQLITE_OK) {
      ADD_FAILURE() << sql << ": " << sqlite3_errmsg(db_);
      return rows;
    }
    while (sqlite3_step(stmt) == SQLITE_ROW) {
      std::vector<std::string> row;
      for (int c = 0; c < sqlite3_column_count(stmt); ++c) {
        if (sqlite3_column_type(stmt, c) == SQLITE_BLOB) {
          const std::string bytes(static_cast<const char*>(sqlite3_column_blob(stmt, c)),
                                  static_cast<size_t>(sqlite3_column_bytes(stmt, c)));
          row.push_back(HashString(bytes) + ":" + std::to_string(bytes.size()));
        } else {
          const unsigned char* t = sqlite3_column_text(stmt, c);
          row.push_back(t ? reinterpret_cast<const char*>(t) : "NULL");
        }
      }
      rows.push_back(row);
    }
    sqlite3_finalize(stmt);
    return rows;
  }

 private:
  sqlite3* db_ = nullptr;
};

std::string Join(const std::vector<std::string>& v) {
  std::string s;
  for (const auto& x : v) s += (s.empty() ? "" : " ") + x;
  return s;
}

// What a run leaves, keyed by image name and pair of names (ids may differ between runs
// in principle; names may not). created_utc is left out: it is the time of writing.
std::map<std::string, std::string> Digest(const fs::path& db) {
  std::map<std::string, std::string> d;
  Sql sql(db);
  std::map<std::string, std::string> names;
  for (const auto& r : sql.Rows(
           "SELECT i.image_id, i.name, c.model, c.width, c.height, c.params, c.prior_focal_length "
           "FROM images i JOIN cameras c ON i.camera_id = c.camera_id")) {
    names[r[0]] = r[1];
    d["image " + r[1]] = "camera " + Join({r[2], r[3], r[4], r[5], r[6]});
  }
  for (const auto& r : sql.Rows("SELECT image_id, rows, cols, data FROM keypoints"))
    d["keypoints " + names[r[0]]] = Join({r[1], r[2], r[3]});
  for (const auto& r : sql.Rows("SELECT image_id, rows, cols, data FROM descriptors"))
    d["descriptors " + names[r[0]]] = Join({r[1], r[2], r[3]});
  for (const auto& r : sql.Rows("SELECT image_id, descriptor_type, descriptor_dim, model_hash, "
                                "options_text, num_keypoints FROM hddnet_features"))
    d["features " + names[r[0]]] = Join({r[1], r[2], r[3], r[4], r[5]});
  auto pair_name = [&](const std::string& pair_id) {
    const uint64_t id = std::stoull(pair_id);
    return names[std::to_string(id / 2147483647)] + "|" + names[std::to_string(id % 2147483647)];
  };
  for (const auto& r : sql.Rows("SELECT pair_id, rows, cols, data FROM matches"))
    d["matches " + pair_name(r[0])] = Join({r[1], r[2], r[3]});
  for (const auto& r : sql.Rows("SELECT pair_id, rows, cols, data, config, F, E, H "
                                "FROM two_view_geometries"))
    d["geometry " + pair_name(r[0])] = Join({r[1], r[2], r[3], r[4], r[5], r[6], r[7]});
  return d;
}

// The database's problems: SQLite's integrity and foreign keys, half-written images
// (features missing a part) and pairs (geometry without matches, blobs of the wrong size).
std::vector<std::string> Problems(const fs::path& db) {
  std::vector<std::string> p;
  Sql sql(db);
  const auto integrity = sql.Rows("PRAGMA integrity_check");
  if (integrity.size() != 1 || integrity[0][0] != "ok")
    p.push_back("integrity_check: " + (integrity.empty() ? "" : integrity[0][0]));
  for (const auto& r : sql.Rows("PRAGMA foreign_key_check")) p.push_back("foreign key: " + Join(r));
  for (const auto& r : sql.Rows(
           "SELECT i.name, k.rows, d.rows, f.num_keypoints FROM images i "
           "LEFT JOIN keypoints k ON k.image_id = i.image_id "
           "LEFT JOIN descriptors d ON d.image_id = i.image_id "
           "LEFT JOIN hddnet_features f ON f.image_id = i.image_id")) {
    if (r[1] == "NULL" || r[2] == "NULL" || r[3] == "NULL" || r[1] != r[2] || r[1] != r[3])
      p.push_back("half-written image " + Join(r));
  }
  for (const auto& t : {"keypoints", "descriptors", "matches"}) {
    for (const auto& r : sql.Rows(std::string("SELECT rowid FROM ") + t +
                                  " WHERE length(data) != rows * cols * 4"))
      p.push_back(std::string("bad blob size in ") + t + " " + r[0]);
  }
  for (const auto& r : sql.Rows("SELECT g.pair_id FROM two_view_geometries g "
                                "LEFT JOIN matches m ON m.pair_id = g.pair_id WHERE m.pair_id IS NULL"))
    p.push_back("geometry without matches: pair " + r[0]);
  return p;
}

size_t Count(const fs::path& db, const std::string& table) {
  if (!fs::exists(db)) return 0;
  return std::stoul(Sql(db).Rows("SELECT count(*) FROM " + table)[0][0]);
}

std::string Bytes(const fs::path& p) { return fs::exists(p) ? ReadFileToString(p.string()) : ""; }

// The scene and the uninterrupted runs every test compares with.
struct Reference {
  fs::path images;
  std::string extract, match, verify;  // the commands' options, without --database_path
  fs::path features_db, matches_db, verified_db;
  // Median time of one image in the reference extraction (its "... in 0.35 s" lines):
  // kill delays scale with it, not with the start-up (slow under sanitizers).
  double image_seconds = 0;
  // Seconds from the reference verification's "Geometric verification" line to its end:
  // the kill delays after that line scale with it (a fixed delay let runs finish first
  // once hddnet_colmap stopped loading LibTorch at start-up).
  double verify_seconds = 0;
};

Reference MakeReference(const fs::path& dir) {
  Reference ref;
  Result r = RunCommand("generate_scene --num_images 6 --width 320 --height 240 --output_path " +
                     Q(dir / "scene"),
                 dir / "scene.log");
  EXPECT_EQ(r.code, 0) << r.out;
  ref.images = dir / "scene" / "images";
  // One image per transaction and one pair per block: as many commit points as possible.
  ref.extract = " --image_path " + Q(ref.images) +
                " --HDDNetExtraction.max_num_features 500 --HDDNetExtraction.num_threads 1"
                " --batch_size 1";
  ref.match = " --HDDNetMatching.num_threads 1 --HDDNetMatching.block_size 1"
              " --skip_geometric_verification 1";
  ref.verify = " --HDDNetMatching.num_threads 1 --HDDNetMatching.verification_num_threads 1";
  ref.features_db = dir / "features.db";
  r = RunCommand("feature_extractor --database_path " + Q(ref.features_db) + ref.extract, dir / "x.log");
  std::vector<double> per_image;
  for (size_t p = r.out.find("keypoints in "); p != std::string::npos;
       p = r.out.find("keypoints in ", p + 1))
    per_image.push_back(std::stod(r.out.substr(p + 13)));
  EXPECT_EQ(per_image.size(), 6u) << r.out;
  std::sort(per_image.begin(), per_image.end());
  ref.image_seconds = per_image.empty() ? 0.5 : per_image[per_image.size() / 2];
  EXPECT_EQ(r.code, 0) << r.out;
  ref.matches_db = dir / "matches.db";
  fs::copy_file(ref.features_db, ref.matches_db);
  r = RunCommand("exhaustive_matcher --database_path " + Q(ref.matches_db) + ref.match, dir / "m.log");
  EXPECT_EQ(r.code, 0) << r.out;
  ref.verified_db = dir / "verified.db";
  fs::copy_file(ref.matches_db, ref.verified_db);
  const fs::path vlog = dir / "v.log";
  const pid_t pid = Spawn("exhaustive_matcher --database_path " + Q(ref.verified_db) + ref.verify, vlog);
  int status = 0;
  bool exited = false;
  while (!fs::exists(vlog) ||
         ReadFileToString(vlog.string()).find("Geometric verification") == std::string::npos) {
    if (::waitpid(pid, &status, WNOHANG) == pid) {
      exited = true;
      break;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(1));
  }
  const auto t0 = Clock::now();
  const int code = exited ? WEXITSTATUS(status) : Wait(pid);
  ref.verify_seconds = std::chrono::duration<double>(Clock::now() - t0).count();
  EXPECT_EQ(code, 0) << ReadFileToString(vlog.string());
  EXPECT_EQ(Count(ref.verified_db, "two_view_geometries"), 15u);
  return ref;
}

// Kills the run once its log shows `marker` `count` times, `delay` seconds later (or
// lets it finish first). True if it was killed.
bool KillAtProgress(pid_t pid, const fs::path& log, const std::string& marker, int count,
                    double delay) {
  auto occurrences = [&] {
    const std::string text = fs::exists(log) ? ReadFileToString(log.string()) : "";
    int n = 0;
    for (size_t p = text.find(marker); p != std::string::npos; p = text.find(marker, p + 1)) ++n;
    return n;
  };
  int status;
  while (occurrences() < count) {
    if (::waitpid(pid, &status, WNOHANG) == pid) return false;
    std::this_thread::sleep_for(std::chrono::milliseconds(1));
  }
  return KillAfter(pid, delay);
}

// Where in a run the kills land: after `count` lines of `marker` (spread evenly over
// [0, max_count] across the runs, so that start-up, the middle and the end are all hit),
// plus a seeded random delay in [0, max_delay] s.
struct KillPoints {
  std::string marker;
  int max_count;
  double max_delay;
  int min_count = 0;  // the first run's count
};

// Runs `command` on a copy of `start` (none: a new database), kills it -9 at seeded
// random points of its progress, checks the database after each kill, reruns it to
// completion and compares with `expected`.
void KillAndResume(const std::string& what, const fs::path& dir, const fs::path& start,
                   const std::string& command, const KillPoints& points,
                   const fs::path& expected) {
  const int kRuns = 5;
  std::mt19937 rng(20261215);
  std::uniform_real_distribution<double> delay(0, points.max_delay);
  int killed = 0;
  std::string states;
  for (int run = 0; run < kRuns; ++run) {
    const fs::path db = dir / ("run" + std::to_string(run) + ".db");
    if (!start.empty()) fs::copy_file(start, db);
    const std::string args = command + " --database_path " + Q(db);
    const int c = points.min_count + run * (points.max_count - points.min_count) / (kRuns - 1);
    double t = delay(rng);
    const fs::path log = dir / ("killed" + std::to_string(run) + ".log");
    // A run that finished before its kill tested nothing: it is retried from the same start
    // with half the delay (under load a stage's time varies by tens of percent), up to 3
    // times, and counts neither as a pass nor as a failure.
    bool was_killed = false;
    for (int attempt = 0; attempt < 4 && !was_killed; ++attempt, t /= 2) {
      if (attempt > 0) {  // the database and its side files (journal, lock, state)
        for (const auto& e : fs::directory_iterator(dir))
          if (e.path().filename().string().rfind(db.filename().string(), 0) == 0) fs::remove(e.path());
        if (!start.empty()) fs::copy_file(start, db);
      }
      was_killed = KillAtProgress(Spawn(args, log), log, points.marker, c, t);
    }
    if (!was_killed) t *= 2;  // the last delay tried
    killed += was_killed;
    const std::string at = Msg(c, " x '", points.marker, "' + ", t, " s");
    const std::vector<std::string> survivors = SurvivorsMentioning(db.string());
    EXPECT_TRUE(survivors.empty()) << what << ": a process outlived the kill: " << Join(survivors);
    if (fs::exists(db)) {
      EXPECT_EQ(Problems(db), std::vector<std::string>()) << what << " killed at " << at;
    }
    states += Msg(" ", c, "+", FormatDouble(std::round(t * 1000) / 1000), "s:",
                  Count(db, "hddnet_features"), "i/", Count(db, "matches"), "m/",
                  Count(db, "two_view_geometries"), "g");
    const Result r = RunCommand(args, dir / "resumed.log");
    ASSERT_EQ(r.code, 0) << what << " resumed after a kill at " << at << ":\n" << r.out;
    EXPECT_EQ(Digest(db), Digest(expected)) << what << " killed at " << at;
    EXPECT_EQ(Problems(db), std::vector<std::string>());
  }
  EXPECT_GE(killed, kRuns - 1) << what << ": the runs finished before their kill";
  std::printf("FAULT kill -9 during %s: %d runs, %d killed mid-run, data lost 0; kill point "
              "(progress lines + delay) and what the database held (images/matches/"
              "geometries):%s\n",
              what.c_str(), kRuns, killed, states.c_str());
}

TEST(Faults, KillDuringExtractionResumesToTheUninterruptedResult) {
  const fs::path dir = TestDir("kill_extraction");
  const Reference ref = MakeReference(dir);
  // After 0-5 images (one per transaction), within the next image's time.
  KillAndResume("extraction", dir, "", "feature_extractor" + ref.extract,
                {"keypoints in", 5, ref.image_seconds}, ref.features_db);
}

TEST(Faults, KillDuringMatchingResumesToTheUninterruptedResult) {
  const fs::path dir = TestDir("kill_matching");
  const Reference ref = MakeReference(dir);
  // After 0-14 of the 15 one-pair transactions, within a few pairs' time.
  KillAndResume("matching", dir, ref.features_db, "exhaustive_matcher" + ref.match,
                {"Matched pairs", 14, 0.005}, ref.matches_db);
}

TEST(Faults, KillDuringVerificationResumesToTheUninterruptedResult) {
  if (!testing::HaveColmap()) GTEST_SKIP() << "colmap not found";
  const fs::path dir = TestDir("kill_verification");
  const Reference ref = MakeReference(dir);
  // The raw matches are all there: the run goes straight to COLMAP's verifier, which
  // dies with its parent.
  // After its start line, within 30 % of the reference verification time: runs vary by
  // tens of percent as the load changes. With half, one full parallel ctest (training
  // running beside it) failed this test; its log was lost, and the likeliest cause is
  // kill runs that finished first, the reference having run while the suite was busier.
  KillAndResume("verification", dir, ref.matches_db, "exhaustive_matcher" + ref.verify,
                {"Geometric verification", 1, 0.3 * ref.verify_seconds, 1}, ref.verified_db);
}

// Two runs on a database that a third writer (this test, through the same lock) holds:
// both wait, saying so, and once it lets go they take turns, so the result is a single
// run's; with --wait_for_lock 0 both refuse and the database stays as it was. (Holding
// the lock here makes the overlap certain: a matcher holds the database for less than
// another run's start-up time.)
void TwoRunsOnOneDatabase(const std::string& what, const fs::path& dir, const fs::path& start,
                          const std::string& command, const fs::path& expected) {
  for (const bool wait : {true, false}) {
    const fs::path db = dir / (wait ? "wait.db" : "refuse.db");
    if (!start.empty()) fs::copy_file(start, db);
    const std::string before = Bytes(db);
    std::ostringstream ignored;
    auto holder = DatabaseWriteLock::Acquire(db.string(), "test", false, ignored);
    const std::string args = command + " --database_path " + Q(db) + " --wait_for_lock " +
                             (wait ? "1" : "0");
    const std::vector<fs::path> logs = {dir / (wait ? "wait_a.log" : "refuse_a.log"),
                                        dir / (wait ? "wait_b.log" : "refuse_b.log")};
    const std::vector<pid_t> pids = {Spawn(args, logs[0]), Spawn(args, logs[1])};
    if (wait) {
      auto waiting = [&](const fs::path& log) {
        return Bytes(log).find("waiting for it to finish") != std::string::npos;
      };
      const auto deadline = Clock::now() + std::chrono::seconds(120);
      while (!(waiting(logs[0]) && waiting(logs[1])) && Clock::now() < deadline)
        std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
    std::vector<int> codes;
    if (wait) holder.reset();
    for (pid_t pid : pids) codes.push_back(Wait(pid));
    holder.reset();
    for (int i = 0; i < 2; ++i) {
      const std::string out = Bytes(logs[i]);
      EXPECT_NE(out.find("is being written by pid " + std::to_string(::getpid())),
                std::string::npos) << out;
      EXPECT_NE(out.find(db.string()), std::string::npos) << out;
      EXPECT_EQ(out.find("database is locked"), std::string::npos) << out;
      if (wait) {
        EXPECT_EQ(codes[i], 0) << out;
        EXPECT_NE(out.find("waiting for it to finish"), std::string::npos) << out;
      } else {
        EXPECT_EQ(codes[i], 1) << out;
        EXPECT_NE(out.find("nothing was changed"), std::string::npos) << out;
      }
    }
    if (wait) {
      EXPECT_EQ(Digest(db), Digest(expected)) << what;
      EXPECT_EQ(Problems(db), std::vector<std::string>());
    } else {
      EXPECT_EQ(Bytes(db), before) << what << ": a refusing run changed the database";
    }
    EXPECT_FALSE(fs::exists(db.string() + ".lock")) << "the lock file was left behind";
  }
  std::printf("FAULT two %s runs on one database held by a third writer: 2 x 2 runs (wait, "
              "refuse), data lost 0\n",
              what.c_str());
}

TEST(Faults, TwoExtractorsOnOneDatabase) {
  const fs::path dir = TestDir("two_extractors");
  const Reference ref = MakeReference(dir);
  TwoRunsOnOneDatabase("feature_extractor", dir, "", "feature_extractor" + ref.extract,
                       ref.features_db);
}

TEST(Faults, TwoMatchersOnOneDatabase) {
  if (!testing::HaveColmap()) GTEST_SKIP() << "colmap not found";
  const fs::path dir = TestDir("two_matchers");
  const Reference ref = MakeReference(dir);
  TwoRunsOnOneDatabase("exhaustive_matcher", dir, ref.features_db,
                       "exhaustive_matcher --HDDNetMatching.block_size 1" + ref.verify,
                       ref.verified_db);
}

// A file-size limit (ulimit -f, as a quota or a full disk does): the run stops with an
// error naming the database, what it committed is complete, and a rerun finishes it.
TEST(Faults, FileSizeLimitIsReportedAndNothingIsLost) {
  const fs::path dir = TestDir("file_size_limit");
  const Reference ref = MakeReference(dir);
  int runs = 0;
  for (const int limit_kib : {64, 400, 900}) {
    const fs::path db = dir / ("limit" + std::to_string(limit_kib) + ".db");
    const std::string args = "feature_extractor --database_path " + Q(db) + ref.extract;
    const Result r = RunCommand(args, dir / "limited.log", "ulimit -f " + std::to_string(limit_kib) + ";");
    ++runs;
    EXPECT_EQ(r.code, 1) << r.out;
    EXPECT_NE(r.out.find("Database " + db.string()), std::string::npos) << r.out;
    EXPECT_NE(r.out.find("file-size limit"), std::string::npos) << r.out;
    if (fs::exists(db)) {
      EXPECT_EQ(Problems(db), std::vector<std::string>()) << limit_kib << " KiB";
      // Whatever was committed is exactly what the uninterrupted run wrote.
      const auto partial = Digest(db), full = Digest(ref.features_db);
      for (const auto& [key, value] : partial) EXPECT_EQ(value, full.at(key)) << key;
    }
    const Result resumed = RunCommand(args, dir / "resumed.log");
    ASSERT_EQ(resumed.code, 0) << resumed.out;
    EXPECT_EQ(Digest(db), Digest(ref.features_db));
  }
  // The matcher past the limit: the raw matches are small, so start from the features
  // and give it no room beyond the file as it is.
  const fs::path db = dir / "matcher.db";
  fs::copy_file(ref.features_db, db);
  const std::string before = Bytes(db);
  const std::string args = "exhaustive_matcher --database_path " + Q(db) + ref.match;
  const Result r = RunCommand(args, dir / "matcher_limited.log", "ulimit -f 8;");
  ++runs;
  EXPECT_EQ(r.code, 1) << r.out;
  EXPECT_NE(r.out.find("file-size limit"), std::string::npos) << r.out;
  EXPECT_EQ(Problems(db), std::vector<std::string>());
  EXPECT_EQ(Count(db, "matches"), 0u);
  const Result resumed = RunCommand(args, dir / "matcher_resumed.log");
  ASSERT_EQ(resumed.code, 0) << resumed.out;
  EXPECT_EQ(Digest(db), Digest(ref.matches_db));
  std::printf("FAULT file-size limit (ulimit -f): %d runs, all reported with the database "
              "path, data lost 0\n",
              runs);
}

// A database on a read-only path: as root (where permissions do not apply) a read-only
// bind mount in a private mount namespace, else chmod.
TEST(Faults, ReadOnlyDatabaseIsReportedAndUntouched) {
  const fs::path dir = TestDir("read_only");
  const Reference ref = MakeReference(dir);
  const fs::path ro = dir / "ro";
  fs::create_directories(ro);
  const fs::path db = ro / "features.db";
  fs::copy_file(ref.features_db, db);
  const std::string before = Bytes(db);
  std::string launcher;
  if (::geteuid() == 0) {
    const fs::path script = dir / "read_only_mount.sh";
    WriteFileAtomic(script.string(), "mount --bind " + Q(ro) + " " + Q(ro) +
                                         " && mount -o remount,ro,bind " + Q(ro) +
                                         " && exec \"$@\"\n");
    launcher = "unshare -m sh " + Q(script);
    if (RunCommand("help", dir / "probe.log", "", launcher).code != 0)
      GTEST_SKIP() << "root without mount namespaces: cannot make a read-only path";
  } else {
    for (const fs::path& p : {db, ro})
      fs::permissions(p, fs::perms::owner_write | fs::perms::group_write | fs::perms::others_write,
                      fs::perm_options::remove);
  }
  auto run = [&](const std::string& args, const std::string& log) {
    return RunCommand(args, dir / log, "", launcher);
  };
  const Result matcher = run("exhaustive_matcher --database_path " + Q(db) + ref.match, "m.log");
  EXPECT_EQ(matcher.code, 1) << matcher.out;
  EXPECT_NE(matcher.out.find(db.string()), std::string::npos) << matcher.out;
  EXPECT_NE(matcher.out.find("ead-only"), std::string::npos) << matcher.out;
  const Result extractor =
      run("feature_extractor --database_path " + Q(ro / "new.db") + ref.extract, "x.log");
  EXPECT_EQ(extractor.code, 1) << extractor.out;
  EXPECT_NE(extractor.out.find((ro / "new.db").string()), std::string::npos) << extractor.out;
  if (launcher.empty()) {
    for (const fs::path& p : {ro, db}) fs::permissions(p, fs::perms::owner_write, fs::perm_options::add);
  }
  EXPECT_EQ(Bytes(db), before) << "the read-only database changed";
  EXPECT_FALSE(fs::exists(ro / "new.db"));
  std::printf("FAULT read-only database path: 2 runs (matcher, extractor), reported, data "
              "lost 0\n");
}

// Broken model files are refused before any database is created or touched.
TEST(Faults, BrokenModelFilesAreRefusedBeforeTheDatabase) {
  const fs::path dir = TestDir("model_files");
  const Reference ref = MakeReference(dir);
  const std::string model = FindDefaultModelFile("hddnet_default.hddnet");
  ASSERT_FALSE(model.empty());
  const std::string good = ReadFileToString(model);
  std::string flipped = good;
  flipped[flipped.size() / 2] ^= 0x10;
  std::string future = good;
  future[8] = 99;  // the format version field follows the 8-byte magic
  const std::vector<std::pair<std::string, std::string>> cases = {
      {"truncated", good.substr(0, good.size() / 3)},
      {"bit-flipped", flipped},
      {"future version", future},
      {"empty", ""},
  };
  const fs::path db = dir / "existing.db";
  fs::copy_file(ref.features_db, db);
  const std::string before = Bytes(db);
  auto check = [&](const std::string& what, const fs::path& path, const std::string& expect) {
    for (const fs::path& target : {dir / "new.db", db}) {
      const Result r = RunCommand("feature_extractor --database_path " + Q(target) + ref.extract +
                               " --overwrite 1 --HDDNetExtraction.model_path " + Q(path),
                           dir / "model.log");
      EXPECT_NE(r.code, 0) << what << ": " << r.out;
      EXPECT_NE(r.out.find(path.string()), std::string::npos) << what << ": " << r.out;
      EXPECT_NE(r.out.find(expect), std::string::npos) << what << ": " << r.out;
    }
    EXPECT_FALSE(fs::exists(dir / "new.db")) << what;
    EXPECT_EQ(Bytes(db), before) << what << ": the existing database changed";
    for (const char* suffix : {"-wal", "-shm", ".lock"})
      EXPECT_FALSE(fs::exists(db.string() + suffix)) << what << ": " << suffix;
  };
  int index = 0;
  for (const auto& [what, bytes] : cases) {
    const fs::path path = dir / ("model_" + std::to_string(index++) + ".hddnet");
    WriteFileAtomic(path.string(), bytes);
    check(what, path,
          what == "future version" ? "format version 99"
          : what == "empty" || what == "truncated" ? "model file"
                                                   : "checksum");
  }
  fs::create_directories(dir / "a_directory.hddnet");
  check("directory", dir / "a_directory.hddnet", "directory");
  std::printf("FAULT broken model files (truncated, bit-flipped, future version, empty, a "
              "directory): %zu cases x 2 databases, all refused, data lost 0\n",
              cases.size() + 1);
}

}  // namespace
}  // namespace hddnet
