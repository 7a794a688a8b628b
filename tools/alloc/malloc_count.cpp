// librelazy_malloc_count.so: counts the heap allocations of every thread of a running process,
// at the C allocator (malloc, calloc, realloc, reallocarray, free, posix_memalign, aligned_alloc,
// memalign, valloc, pvalloc), so that what OpenCV, SQLite, libpng and the C++ runtime allocate is
// seen as well as operator new. Loaded with LD_PRELOAD (tests/hil/steady_state_alloc_test.cpp,
// README "No allocation in steady state").
//
// In (environment, read once at load):
//   RELAZY_MALLOC_COUNT_REPORT  the report file, written at exit. Unset: every call passes
//                               straight through and nothing is counted.
//   RELAZY_MALLOC_COUNT_ARM_S   optional: arm this many seconds after load (a POSIX timer that
//   RELAZY_MALLOC_COUNT_DISARM_S  raises the arm / disarm signal; no thread is started)
// Signals (handlers installed at load): SIGRTMIN+4 arms, SIGRTMIN+5 disarms. Only allocations
// made while armed are counted per site; before that each thread's total is kept.
//
// Out: the report (plain text, one thread a block):
//   window <armed seconds>
//   thread <tid> <name> allocations <n> bytes <b> frees <f> before <n before arming> sites <k>
//     site <count> <bytes> overflowed <0|1>
//       <object> 0x<offset in object> <symbol or ?>
// A thread with no allocation at all while armed is listed too (from /proc/self/task at arming
// and disarming), so "0" means "seen and did not allocate", never "not seen".
//
// Hot path: a thread's counters are a slot of a fixed table, claimed on the thread's first
// allocation and found through an initial-exec thread_local pointer (no __tls_get_addr, which may
// itself allocate). Unarmed, an allocation costs one relaxed load and an add; armed, it also takes
// a backtrace() into the slot's fixed site table. Nothing here allocates except backtrace()'s
// first call (the unwinder's dlopen), made once at load. The signal handlers use only open, read,
// getdents64 and close (async-signal-safe) to read the thread names.
#include <dirent.h>
#include <dlfcn.h>
#include <execinfo.h>
#include <fcntl.h>
#include <signal.h>
#include <sys/prctl.h>
#include <sys/syscall.h>
#include <time.h>
#include <unistd.h>

#include <cxxabi.h>
#include <atomic>
#include <cerrno>
#include <cstdarg>
#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>

namespace {

constexpr int kMaxThreads = 128;
constexpr int kSitesPerThread = 128;
constexpr int kDepth = 24;

struct Site {
  std::uint64_t hash;
  std::uint64_t count, bytes;
  int depth;
  void* pc[kDepth];
};

struct Slot {
  pid_t tid;
  char name[16];  // from prctl at the first armed allocation (threads born after arming)
  std::atomic<std::uint64_t> before, allocations, bytes, frees;
  int sites_used;
  std::atomic<bool> overflowed;  // a site beyond kSitesPerThread: counted, stack not kept
  Site sites[kSitesPerThread];
};

struct NamedThread {
  pid_t tid;
  char name[16];
};

Slot g_slots[kMaxThreads];
std::atomic<int> g_slot_count{0};
NamedThread g_names[kMaxThreads];
int g_name_count = 0;  // written by the signal handlers and at exit only

std::atomic<bool> g_enabled{false};
std::atomic<bool> g_armed{false};
std::atomic<std::int64_t> g_armed_ns{0}, g_window_ns{0};
char g_report_path[4096];

__thread Slot* t_slot __attribute__((tls_model("initial-exec"))) = nullptr;
__thread int t_inside __attribute__((tls_model("initial-exec"))) = 0;

// ---- the next allocator, and a bump arena for dlsym's own allocations while it is looked up
using MallocFn = void* (*)(std::size_t);
using CallocFn = void* (*)(std::size_t, std::size_t);
using ReallocFn = void* (*)(void*, std::size_t);
using FreeFn = void (*)(void*);
using MemalignFn = void* (*)(std::size_t, std::size_t);
using PosixMemalignFn = int (*)(void**, std::size_t, std::size_t);
using VallocFn = void* (*)(std::size_t);

MallocFn next_malloc;
CallocFn next_calloc;
ReallocFn next_realloc;
FreeFn next_free;
MemalignFn next_memalign, next_aligned_alloc;
PosixMemalignFn next_posix_memalign;
VallocFn next_valloc, next_pvalloc;

alignas(64) unsigned char g_arena[64 * 1024];
std::atomic<std::size_t> g_arena_used{0};
bool g_resolving = false;
bool g_resolved = false;

bool in_arena(const void* p) {
  return p >= static_cast<const void*>(g_arena) &&
         p < static_cast<const void*>(g_arena + sizeof g_arena);
}

void* arena_alloc(std::size_t n) {
  const std::size_t size = (n + 15) & ~std::size_t{15};
  const std::size_t at = g_arena_used.fetch_add(size);
  if (at + size > sizeof g_arena) return nullptr;
  return g_arena + at;
}

// free first: what dlsym allocates through an already resolved function is freed through it.
void resolve() {
  if (g_resolved || g_resolving) return;
  g_resolving = true;
  next_free = reinterpret_cast<FreeFn>(dlsym(RTLD_NEXT, "free"));
  next_calloc = reinterpret_cast<CallocFn>(dlsym(RTLD_NEXT, "calloc"));
  next_realloc = reinterpret_cast<ReallocFn>(dlsym(RTLD_NEXT, "realloc"));
  next_memalign = reinterpret_cast<MemalignFn>(dlsym(RTLD_NEXT, "memalign"));
  next_aligned_alloc = reinterpret_cast<MemalignFn>(dlsym(RTLD_NEXT, "aligned_alloc"));
  next_posix_memalign = reinterpret_cast<PosixMemalignFn>(dlsym(RTLD_NEXT, "posix_memalign"));
  next_valloc = reinterpret_cast<VallocFn>(dlsym(RTLD_NEXT, "valloc"));
  next_pvalloc = reinterpret_cast<VallocFn>(dlsym(RTLD_NEXT, "pvalloc"));
  next_malloc = reinterpret_cast<MallocFn>(dlsym(RTLD_NEXT, "malloc"));
  g_resolving = false;
  g_resolved = true;
}

// ---- per-thread counting
Slot* claim_slot() {
  const int i = g_slot_count.fetch_add(1, std::memory_order_relaxed);
  if (i >= kMaxThreads) return nullptr;  // more threads than the table: not counted
  Slot* s = &g_slots[i];
  s->tid = static_cast<pid_t>(syscall(SYS_gettid));
  return s;
}

std::uint64_t stack_hash(void* const* pc, int n) {
  std::uint64_t h = 1469598103934665603ull;  // FNV-1a over the return addresses
  for (int i = 0; i < n; ++i) {
    h ^= reinterpret_cast<std::uintptr_t>(pc[i]);
    h *= 1099511628211ull;
  }
  return h;
}

__attribute__((noinline)) void record_site(Slot* s, std::size_t n) {
  void* pc[kDepth];
  const int depth = backtrace(pc, kDepth);
  const std::uint64_t h = stack_hash(pc, depth);
  for (int i = 0; i < s->sites_used; ++i) {
    Site& site = s->sites[i];
    if (site.hash == h && site.depth == depth) {
      ++site.count;
      site.bytes += n;
      return;
    }
  }
  if (s->sites_used == kSitesPerThread) {
    s->overflowed.store(true, std::memory_order_relaxed);
    return;
  }
  Site& site = s->sites[s->sites_used];
  site.hash = h;
  site.count = 1;
  site.bytes = n;
  site.depth = depth;
  std::memcpy(site.pc, pc, sizeof(void*) * static_cast<std::size_t>(depth));
  ++s->sites_used;
}

inline void bump(std::atomic<std::uint64_t>& c, std::uint64_t by) {
  c.store(c.load(std::memory_order_relaxed) + by, std::memory_order_relaxed);  // one writer
}

inline void count_allocation(std::size_t n) {
  if (!g_enabled.load(std::memory_order_relaxed) || t_inside) return;
  Slot* s = t_slot;
  if (!s) {
    t_inside = 1;
    s = t_slot = claim_slot();
    t_inside = 0;
    if (!s) return;
  }
  if (!g_armed.load(std::memory_order_relaxed)) {
    bump(s->before, 1);
    return;
  }
  t_inside = 1;  // backtrace and prctl may allocate: those are not the caller's
  bump(s->allocations, 1);
  bump(s->bytes, n);
  if (s->name[0] == 0) prctl(PR_GET_NAME, s->name, 0, 0, 0);
  record_site(s, n);
  t_inside = 0;
}

inline void count_free(void* p) {
  if (!p || !g_armed.load(std::memory_order_relaxed) || t_inside) return;
  if (Slot* s = t_slot) bump(s->frees, 1);
}

// ---- thread names from /proc/self/task, async-signal-safe (no allocation, no stdio)
int read_comm(pid_t tid, char* name) {
  char path[64] = "/proc/self/task/";
  char digits[16];
  int n = 0;
  for (unsigned v = static_cast<unsigned>(tid); v > 0 || n == 0; v /= 10)
    digits[n++] = static_cast<char>('0' + v % 10);
  std::size_t at = std::strlen(path);
  while (n > 0) path[at++] = digits[--n];
  std::memcpy(path + at, "/comm", 6);
  const int fd = open(path, O_RDONLY | O_CLOEXEC);
  if (fd < 0) return -1;
  const ssize_t got = read(fd, name, 15);
  close(fd);
  if (got <= 0) return -1;
  name[got] = 0;
  for (ssize_t i = 0; i < got; ++i)
    if (name[i] == '\n') name[i] = 0;
  return 0;
}

void snapshot_thread_names() {
  const int fd = open("/proc/self/task", O_RDONLY | O_DIRECTORY | O_CLOEXEC);
  if (fd < 0) return;
  alignas(8) char buf[4096];
  for (;;) {
    const long got = syscall(SYS_getdents64, fd, buf, sizeof buf);
    if (got <= 0) break;
    for (long off = 0; off < got;) {
      const auto* d = reinterpret_cast<const struct dirent64*>(buf + off);
      off += d->d_reclen;
      if (d->d_name[0] < '0' || d->d_name[0] > '9') continue;
      pid_t tid = 0;
      for (const char* c = d->d_name; *c >= '0' && *c <= '9'; ++c) tid = tid * 10 + (*c - '0');
      int i = 0;
      while (i < g_name_count && g_names[i].tid != tid) ++i;
      if (i == g_name_count) {
        if (g_name_count == kMaxThreads) continue;
        ++g_name_count;
      }
      g_names[i].tid = tid;
      if (read_comm(tid, g_names[i].name) != 0) std::memcpy(g_names[i].name, "?", 2);
    }
  }
  close(fd);
}

std::int64_t mono_ns() {
  timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return static_cast<std::int64_t>(ts.tv_sec) * 1'000'000'000 + ts.tv_nsec;
}

void arm() {
  if (g_armed.load()) return;
  snapshot_thread_names();
  g_armed_ns.store(mono_ns());
  g_armed.store(true);
}

void disarm() {
  if (!g_armed.load()) return;
  g_armed.store(false);
  g_window_ns.fetch_add(mono_ns() - g_armed_ns.load());
  snapshot_thread_names();  // the names the threads have now (set after their start)
}

extern "C" void on_arm(int) {
  const int e = errno;
  arm();
  errno = e;
}
extern "C" void on_disarm(int) {
  const int e = errno;
  disarm();
  errno = e;
}

void arm_timer(const char* env, int signo) {
  const char* v = std::getenv(env);
  if (!v || !*v) return;
  const double s = std::strtod(v, nullptr);
  sigevent ev{};
  ev.sigev_notify = SIGEV_SIGNAL;
  ev.sigev_signo = signo;
  timer_t timer;
  if (timer_create(CLOCK_MONOTONIC, &ev, &timer) != 0) return;
  itimerspec when{};
  when.it_value.tv_sec = static_cast<time_t>(s);
  when.it_value.tv_nsec = static_cast<long>((s - static_cast<double>(when.it_value.tv_sec)) * 1e9);
  if (when.it_value.tv_sec == 0 && when.it_value.tv_nsec == 0) when.it_value.tv_nsec = 1;
  timer_settime(timer, 0, &when, nullptr);
}

// ---- the report
const char* name_of(const Slot& s) {
  for (int i = 0; i < g_name_count; ++i)
    if (g_names[i].tid == s.tid) return g_names[i].name;
  return s.name[0] ? s.name : "?";
}

void put(int fd, const char* fmt, ...) __attribute__((format(printf, 2, 3)));
void put(int fd, const char* fmt, ...) {
  char line[1024];
  va_list ap;
  va_start(ap, fmt);
  const int n = std::vsnprintf(line, sizeof line, fmt, ap);
  va_end(ap);
  if (n > 0)
    (void)!write(fd, line, static_cast<std::size_t>(n) < sizeof line ? n : sizeof line - 1);
}

void write_frame(int fd, void* pc) {
  // A return address: the call is the byte before it (what addr2line should be asked about).
  const auto at = reinterpret_cast<std::uintptr_t>(pc) - 1;
  Dl_info info{};
  if (!dladdr(reinterpret_cast<void*>(at), &info) || !info.dli_fname) {
    put(fd, "      ? 0x%zx ?\n", static_cast<std::size_t>(at));
    return;
  }
  const auto off = at - reinterpret_cast<std::uintptr_t>(info.dli_fbase);
  const char* obj = info.dli_fname[0] ? info.dli_fname : "/proc/self/exe";
  if (!info.dli_sname) {
    put(fd, "      %s 0x%zx ?\n", obj, static_cast<std::size_t>(off));
    return;
  }
  int status = 0;
  char* demangled = abi::__cxa_demangle(info.dli_sname, nullptr, nullptr, &status);
  put(fd, "      %s 0x%zx %.700s\n", obj, static_cast<std::size_t>(off),
      status == 0 && demangled ? demangled : info.dli_sname);
  next_free(demangled);
}

bool in_this_library(void* pc) {
  Dl_info self{}, info{};
  return dladdr(reinterpret_cast<void*>(&record_site), &self) &&
         dladdr(reinterpret_cast<void*>(reinterpret_cast<std::uintptr_t>(pc) - 1), &info) &&
         self.dli_fbase == info.dli_fbase;
}

void write_report() {
  disarm();
  const int fd = open(g_report_path, O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd < 0) return;
  put(fd, "relazy_malloc_count 1\nwindow %.3f\n", static_cast<double>(g_window_ns.load()) * 1e-9);
  const int slots = g_slot_count.load() < kMaxThreads ? g_slot_count.load() : kMaxThreads;
  if (g_slot_count.load() > kMaxThreads)
    put(fd, "untracked_threads %d\n", g_slot_count.load() - kMaxThreads);
  for (int i = 0; i < slots; ++i) {
    Slot& s = g_slots[i];
    put(fd, "thread %d %s allocations %llu bytes %llu frees %llu before %llu sites %d%s\n",
        static_cast<int>(s.tid), name_of(s), static_cast<unsigned long long>(s.allocations.load()),
        static_cast<unsigned long long>(s.bytes.load()),
        static_cast<unsigned long long>(s.frees.load()),
        static_cast<unsigned long long>(s.before.load()), s.sites_used,
        s.overflowed.load() ? " overflowed" : "");
    for (int k = 0; k < s.sites_used; ++k) {
      const Site& site = s.sites[k];
      put(fd, "  site %llu %llu\n", static_cast<unsigned long long>(site.count),
          static_cast<unsigned long long>(site.bytes));
      int first = 0;
      while (first < site.depth - 1 && in_this_library(site.pc[first])) ++first;
      for (int f = first; f < site.depth; ++f) write_frame(fd, site.pc[f]);
    }
  }
  // Threads seen in /proc that never allocated at all.
  for (int n = 0; n < g_name_count; ++n) {
    bool has_slot = false;
    for (int i = 0; i < slots && !has_slot; ++i) has_slot = g_slots[i].tid == g_names[n].tid;
    if (!has_slot)
      put(fd, "thread %d %s allocations 0 bytes 0 frees 0 before 0 sites 0\n",
          static_cast<int>(g_names[n].tid), g_names[n].name);
  }
  put(fd, "end\n");
  close(fd);
}

__attribute__((constructor)) void start() {
  resolve();
  const char* path = std::getenv("RELAZY_MALLOC_COUNT_REPORT");
  if (!path || !*path || std::strlen(path) >= sizeof g_report_path) return;
  std::strcpy(g_report_path, path);
  t_inside = 1;
  void* warm[4];
  backtrace(warm, 4);  // the unwinder's dlopen of libgcc_s, now rather than on a hot path
  struct sigaction sa {};
  sigemptyset(&sa.sa_mask);
  sa.sa_flags = SA_RESTART;
  sa.sa_handler = on_arm;
  sigaction(SIGRTMIN + 4, &sa, nullptr);
  sa.sa_handler = on_disarm;
  sigaction(SIGRTMIN + 5, &sa, nullptr);
  arm_timer("RELAZY_MALLOC_COUNT_ARM_S", SIGRTMIN + 4);
  arm_timer("RELAZY_MALLOC_COUNT_DISARM_S", SIGRTMIN + 5);
  t_inside = 0;
  g_enabled.store(true);
}

__attribute__((destructor)) void finish() {
  if (!g_enabled.load()) return;
  t_inside = 1;
  write_report();
  g_enabled.store(false);
}

}  // namespace

// ---- the interposed C allocator
extern "C" {

void* malloc(std::size_t n) {
  if (!next_malloc) {
    resolve();
    if (!next_malloc) return arena_alloc(n);
  }
  void* p = next_malloc(n);
  if (p) count_allocation(n);
  return p;
}

void free(void* p) {
  if (in_arena(p)) return;
  if (!next_free) resolve();
  if (!next_free) return;  // only while dlsym runs: a block it freed is leaked
  count_free(p);
  next_free(p);
}

void* calloc(std::size_t count, std::size_t size) {
  if (!next_calloc) {
    resolve();
    if (!next_calloc) {
      if (size && count > SIZE_MAX / size) return nullptr;
      return arena_alloc(count * size);  // static storage: already zero
    }
  }
  void* p = next_calloc(count, size);
  if (p) count_allocation(count * size);
  return p;
}

void* realloc(void* p, std::size_t n) {
  if (in_arena(p)) {
    void* q = malloc(n);
    const std::size_t held =
        static_cast<std::size_t>(g_arena + sizeof g_arena - static_cast<unsigned char*>(p));
    if (q) std::memcpy(q, p, n < held ? n : held);  // the block's own length is not kept
    return q;
  }
  if (!next_realloc) resolve();
  if (!next_realloc) return arena_alloc(n);
  void* q = next_realloc(p, n);
  if (q && n > 0) count_allocation(n);  // grow or move: an allocation either way
  if (p && n == 0) count_free(p);
  return q;
}

void* reallocarray(void* p, std::size_t count, std::size_t size) {
  if (size && count > SIZE_MAX / size) {
    errno = ENOMEM;
    return nullptr;
  }
  return realloc(p, count * size);
}

int posix_memalign(void** out, std::size_t align, std::size_t n) {
  if (!next_posix_memalign) resolve();
  const int r = next_posix_memalign(out, align, n);
  if (r == 0) count_allocation(n);
  return r;
}

void* aligned_alloc(std::size_t align, std::size_t n) {
  if (!next_aligned_alloc) resolve();
  void* p = next_aligned_alloc(align, n);
  if (p) count_allocation(n);
  return p;
}

void* memalign(std::size_t align, std::size_t n) {
  if (!next_memalign) resolve();
  void* p = next_memalign(align, n);
  if (p) count_allocation(n);
  return p;
}

void* valloc(std::size_t n) {
  if (!next_valloc) resolve();
  void* p = next_valloc(n);
  if (p) count_allocation(n);
  return p;
}

void* pvalloc(std::size_t n) {
  if (!next_pvalloc) resolve();
  void* p = next_pvalloc(n);
  if (p) count_allocation(n);
  return p;
}

}  // extern "C"
