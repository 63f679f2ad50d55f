// SPDX-License-Identifier: BSD-3-Clause
//
// lodestone demo [--out DIR] [--speed X] [--reloc-speed X] [--mappers N] [--seed S]
//                [--map-s T] [--reloc-s T] [--console HOST:PORT | --no-console] [--no-report]
//                [--keep] [--quick] [--quiet]
// The whole system on this machine, nothing to configure, on a live one-screen status:
//   0. a temporary store with the cafe's beacons (deploy.csv) and two device tokens
//      (`lodestone device add`), and `lodestoned` on a free localhost port; where mosquitto is
//      installed, a broker on another and the web console (`lodestone console`) at --console
//      (127.0.0.1:8080, or a free port when that one is taken), live while the demo runs;
//   1. `lodestone phone --scenario cafe --count 3 --explore --radio`: three phones (--mappers)
//      survey the cafe of the world model (hw/sim/world) for --map-s (180 s, at --speed 10);
//      the five beacons and the tags run the real firmware on simulated DW1000s; their
//      sessions in lodestoned converge and build the crowd map;
//   2. once the map is published, a fresh phone (another device, another walker) starts its app
//      and relocalizes from it (--reloc-s 30 s at --reloc-speed 2).
// Each phone compares the poses lodestoned sends back with the world's truth and writes its
// state to a status file every 0.2 s; this command draws those on one screen. Then the
// evaluation report (`lodestone eval` on the cafe and the office, one seed) is written to DIR
// with the demo's own summary (demo.json, lodestoned.log) and the console's last picture
// (console.html, console.json), and the paths are printed. Virtual
// time runs --speed times real time. --quick: shorter walks, a short cafe-only report (tests).
// --keep: keep the temporary store and logs (their folder is printed).
#include <algorithm>
#include <cerrno>
#include <chrono>
#include <cmath>
#include <csignal>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fcntl.h>
#include <fstream>
#include <netinet/in.h>
#include <spawn.h>
#include <sstream>
#include <string>
#include <sys/socket.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <thread>
#include <unistd.h>
#include <vector>

#include "cli/common.hpp"
#include "eval/eval.hpp"
#include "io/error.hpp"
#include "world.hpp"
#ifdef LODESTONE_HAVE_STORE
#include "session/crowd_map.hpp"
#include "store/store.hpp"
#endif

namespace lodestone::cli
{

#ifdef LODESTONE_HAVE_STORE
namespace
{

constexpr double kPi = 3.14159265358979323846;

volatile std::sig_atomic_t g_stop = 0;
void on_signal(int)
{
	g_stop = 1;
}

double wall_now()
{
	return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch())
		.count();
}

std::string self_dir()
{
	char b[4096];
	const ssize_t n = ::readlink("/proc/self/exe", b, sizeof(b) - 1);
	if (n <= 0) {
		return ".";
	}
	b[n] = 0;
	std::string s(b);
	const auto slash = s.rfind('/');
	return slash == std::string::npos ? "." : s.substr(0, slash);
}

std::string slurp(const std::string &path)
{
	std::ifstream f(path);
	std::stringstream ss;
	ss << f.rdbuf();
	return ss.str();
}

// A child process with stdout and stderr to files.
class Child
{
      public:
	Child() = default;
	Child(const Child &) = delete;
	Child &operator=(const Child &) = delete;
	~Child()
	{
		stop();
	}
	void start(const std::vector<std::string> &args, const std::string &out,
		   const std::string &err)
	{
		posix_spawn_file_actions_t fa;
		posix_spawn_file_actions_init(&fa);
		posix_spawn_file_actions_addopen(&fa, 0, "/dev/null", O_RDONLY, 0);
		posix_spawn_file_actions_addopen(&fa, 1, out.c_str(), O_WRONLY | O_CREAT | O_TRUNC,
						 0644);
		posix_spawn_file_actions_addopen(&fa, 2, err.c_str(), O_WRONLY | O_CREAT | O_APPEND,
						 0644);
		std::vector<char *> argv;
		argv.reserve(args.size() + 1);
		for (const auto &a : args) {
			argv.push_back(const_cast<char *>(a.c_str()));
		}
		argv.push_back(nullptr);
		const int rc = posix_spawn(&pid_, argv[0], &fa, nullptr, argv.data(), environ);
		posix_spawn_file_actions_destroy(&fa);
		if (rc != 0) {
			pid_ = -1;
			throw io::InputError(args[0], 0,
					     std::string("cannot start: ") + std::strerror(rc));
		}
	}
	/// @return true once it has exited (its status in status())
	bool exited()
	{
		if (pid_ <= 0) {
			return true;
		}
		int st = 0;
		if (::waitpid(pid_, &st, WNOHANG) == pid_) {
			pid_ = -1;
			status_ = WIFEXITED(st) ? WEXITSTATUS(st) : 128 + WTERMSIG(st);
			return true;
		}
		return false;
	}
	void stop()
	{
		if (pid_ > 0) {
			::kill(pid_, SIGTERM);
			int st = 0;
			for (int i = 0; i < 100 && ::waitpid(pid_, &st, WNOHANG) != pid_; i++) {
				std::this_thread::sleep_for(std::chrono::milliseconds(50));
				if (i == 99) {
					::kill(pid_, SIGKILL);
					::waitpid(pid_, &st, 0);
				}
			}
			status_ = WIFEXITED(st) ? WEXITSTATUS(st) : 128 + WTERMSIG(st);
			pid_ = -1;
		}
	}
	int status() const noexcept
	{
		return status_;
	}

      private:
	pid_t pid_ = -1;
	int status_ = -1;
};

// Run a command to its end; its stdout.
std::string run_capture(const std::vector<std::string> &args, const std::string &dir)
{
	Child c;
	c.start(args, dir + "/cmd.out", dir + "/cmd.err");
	while (!c.exited()) {
		std::this_thread::sleep_for(std::chrono::milliseconds(10));
	}
	std::string o = slurp(dir + "/cmd.out");
	if (c.status() != 0) {
		throw io::InputError(args[0], 0, "failed: " + slurp(dir + "/cmd.err"));
	}
	while (!o.empty() && (o.back() == '\n' || o.back() == '\r')) {
		o.pop_back();
	}
	return o;
}

int free_port()
{
	const int fd = ::socket(AF_INET, SOCK_STREAM, 0);
	sockaddr_in a{};
	a.sin_family = AF_INET;
	a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
	socklen_t n = sizeof(a);
	if (fd < 0 || ::bind(fd, reinterpret_cast<sockaddr *>(&a), sizeof(a)) != 0 ||
	    ::getsockname(fd, reinterpret_cast<sockaddr *>(&a), &n) != 0) {
		if (fd >= 0) {
			::close(fd);
		}
		throw io::InputError("localhost", 0, "no free port");
	}
	::close(fd);
	return ntohs(a.sin_port);
}

bool can_connect(int port)
{
	const int fd = ::socket(AF_INET, SOCK_STREAM, 0);
	sockaddr_in a{};
	a.sin_family = AF_INET;
	a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
	a.sin_port = htons(static_cast<std::uint16_t>(port));
	const bool ok = fd >= 0 && ::connect(fd, reinterpret_cast<sockaddr *>(&a), sizeof(a)) == 0;
	if (fd >= 0) {
		::close(fd);
	}
	return ok;
}

// A field of one flat JSON object line (the phones' status lines): its raw text.
std::string field(const std::string &line, const char *key)
{
	const std::string k = std::string("\"") + key + "\":";
	const auto at = line.find(k);
	if (at == std::string::npos) {
		return "";
	}
	std::size_t b = at + k.size(), e = b;
	if (b < line.size() && line[b] == '"') {
		e = line.find('"', b + 1);
		return e == std::string::npos ? "" : line.substr(b + 1, e - b - 1);
	}
	while (e < line.size() && line[e] != ',' && line[e] != '}') {
		e++;
	}
	return line.substr(b, e - b);
}
double number(const std::string &line, const char *key)
{
	const std::string v = field(line, key);
	char *end = nullptr;
	const double d = std::strtod(v.c_str(), &end);
	return v.empty() || end == v.c_str() ? NAN : d;
}

std::vector<std::string> lines_of(const std::string &path)
{
	std::vector<std::string> v;
	std::istringstream in(slurp(path));
	for (std::string l; std::getline(in, l);) {
		if (!l.empty()) {
			v.push_back(l);
		}
	}
	return v;
}

struct Act {
	std::string title, status;
	std::vector<std::string> last; // the newest status lines
	bool started = false, done = false;
};

void screen(FILE *f, bool tty, double elapsed, const world::Scenario &sc, int port,
	    const std::string &dir, const std::string &console, const std::vector<Act> &acts,
	    int act)
{
	if (tty) {
		std::fprintf(f, "\033[H\033[2J");
	}
	std::fprintf(f,
		     "Lodestone demo: %s (%.0f m², %zu beacons), lodestoned on 127.0.0.1:%d — "
		     "%.0f s\n",
		     sc.name.c_str(), sc.area_m2(), sc.beacons.size(), port, elapsed);
	std::fprintf(f, "store   %s/site.db (temporary)\n", dir.c_str());
	if (!console.empty()) {
		std::fprintf(f, "console %s\n", console.c_str());
	}
	std::fprintf(f,
		     "radio   %zu beacons and each phone's tag run the firmware on simulated "
		     "DW1000s\n",
		     sc.beacons.size());
	std::fprintf(f, "%s\n\n", acts[static_cast<std::size_t>(act)].title.c_str());
	std::fprintf(f, "%-10s %-13s %12s %12s %7s  %-5s %s\n", "device", "state", "position err",
		     "heading err", "ranges", "map", "");
	for (const auto &a : acts) {
		if (!a.started) {
			std::fprintf(f, "%-10s %-13s %12s %12s %7s  %-5s %s\n", "visitor", "-", "-",
				     "-", "-", "-", "its app starts once the map is published");
			continue;
		}
		if (a.last.empty()) {
			std::fprintf(
				f,
				"%-10s %-13s   (the firmware of the beacons and the tags ranges "
				"along the walks first)\n",
				"...", "starting");
		}
		for (const auto &l : a.last) {
			const double pe = number(l, "position_err_m"),
				     he = number(l, "heading_err_deg");
			const double fix = number(l, "time_to_fix_s"), t = number(l, "t");
			char ps[32] = "-", hs[32] = "-", note[96] = "";
			if (std::isfinite(pe)) {
				std::snprintf(ps, sizeof(ps), "%.2f m", pe);
				std::snprintf(hs, sizeof(hs), "%.1f°", he);
			}
			if (std::isfinite(fix)) {
				std::snprintf(note, sizeof(note), "fix %.1f s after its start",
					      fix);
			} else if (std::isfinite(t)) {
				std::snprintf(note, sizeof(note), "%.0f s into its walk", t);
			}
			const std::string mv = field(l, "map_version");
			std::fprintf(f, "%-10s %-13s %12s %12s %7s  %-5s %s%s\n",
				     field(l, "device").c_str(), field(l, "state").c_str(), ps, hs,
				     field(l, "ranges").c_str(),
				     mv == "0" ? "none" : ("v" + mv).c_str(), note,
				     field(l, "done") == "true" ? " (done)" : "");
		}
	}
	std::fflush(f);
}

} // namespace
#endif

int cmd_demo(int argc, char **argv)
{
#ifndef LODESTONE_HAVE_STORE
	(void)argc, (void)argv;
	throw UsageError("lodestone demo: this build has no service (lodestoned, the store)");
#else
	const Args a("lodestone demo", argc, argv, 2,
		     {{"out", true},
		      {"speed", true},
		      {"seed", true},
		      {"map-s", true},
		      {"reloc-s", true},
		      {"reloc-speed", true},
		      {"console", true},
		      {"no-console", false},
		      {"mappers", true},
		      {"no-report", false},
		      {"keep", false},
		      {"quick", false},
		      {"quiet", false}});
	const bool quick = a.has("quick");
	const std::string out = a.get("out", "build/demo");
	const double speed = a.number("speed", quick ? 20 : 10);
	const double reloc_speed = a.number("reloc-speed", quick ? 20 : 2);
	const int mappers = static_cast<int>(a.integer("mappers", 3, 1, 8));
	const std::uint64_t seed = static_cast<std::uint64_t>(a.integer("seed", 1, 0, 1ll << 40));
	const double map_s = a.number("map-s", quick ? 90 : 180);
	const double reloc_s = a.number("reloc-s", quick ? 15 : 30);
	if (!(speed > 0 && speed <= 50) || !(reloc_speed > 0 && reloc_speed <= 50) ||
	    !(map_s >= 10 && map_s <= 3600) || !(reloc_s >= 5 && reloc_s <= 600)) {
		throw UsageError("lodestone demo: --speed and --reloc-speed in (0, 50], --map-s in "
				 "[10, 3600], "
				 "--reloc-s in [5, 600]");
	}
	const bool quiet = a.has("quiet"), tty = isatty(1) != 0;
	::mkdir(out.c_str(), 0755);
	const double w0 = wall_now();

	const world::Scenario sc = world::load_scenario(world::find_scenario("cafe"));
	const std::string bin = self_dir();
	const std::string lodestone = bin + "/lodestone", lodestoned = bin + "/lodestoned";
	if (::access(lodestoned.c_str(), X_OK) != 0) {
		throw io::InputError(lodestoned, 0, "not found: build it (make)");
	}
	char tmpl[] = "/tmp/lodestone-demo-XXXXXX";
	if (!::mkdtemp(tmpl)) {
		throw io::InputError(tmpl, 0, "cannot create a temporary folder");
	}
	const std::string dir = tmpl;

	// 0. the site: beacons, the hardware's range bias, two devices; the gateway
	{
		std::ofstream d(dir + "/deploy.csv");
		for (const auto &b : sc.beacons) {
			d << b.id << ',' << b.x << ',' << b.y << ',' << b.z << '\n';
		}
		std::ofstream c(dir + "/site.conf");
		c << "# written by lodestone demo\nbeacons.file = " << dir << "/deploy.csv\n"
		  << "estimator.range_bias_m = " << sc.uwb.bias_m
		  << "  # the beacons' calibration\nlog.level = 1\n"
		  << "# the phones send --speed times faster than real ones\n"
		  << "rate.messages_per_s = " << 1000 * std::ceil(std::max(speed, reloc_speed))
		  << "\nrate.burst = " << 2000 * std::ceil(std::max(speed, reloc_speed)) << "\n";
		for (const auto &[key, value] : sc.gateway) {
			c << key << " = " << value << "  # the site's (scenario file)\n";
		}
	}
	// the broker and the web console, where mosquitto is installed
	const bool want_console = !a.has("no-console");
	std::string mosquitto;
	for (const char *p : {"/usr/sbin/mosquitto", "/usr/local/sbin/mosquitto"}) {
		if (mosquitto.empty() && ::access(p, X_OK) == 0) {
			mosquitto = p;
		}
	}
	if (want_console && mosquitto.empty() && !quiet) {
		std::printf("demo: no mosquitto here (apt install mosquitto): running without the "
			    "broker and the web console\n");
	}
	const bool with_console = want_console && !mosquitto.empty();
	std::string console_listen = a.get("console", "127.0.0.1:8080");
	{
		const auto colon = console_listen.rfind(':');
		char *end = nullptr;
		const long p = colon == std::string::npos
				       ? -1
				       : std::strtol(console_listen.c_str() + colon + 1, &end, 10);
		if (p < 0 || p > 65535 || !end || *end) {
			throw UsageError("lodestone demo: --console: expected HOST:PORT, got '" +
					 console_listen + "'");
		}
		if (with_console && (p == 0 || can_connect(static_cast<int>(p)))) {
			// taken (another console, a web server): a free one, said on the screen
			console_listen =
				console_listen.substr(0, colon + 1) + std::to_string(free_port());
		}
	}
	const std::string store = dir + "/site.db";
	const std::string tok_mapper =
		run_capture({lodestone, "device", "add", "--store", store, "--id", "mapper"}, dir);
	const std::string tok_visitor =
		run_capture({lodestone, "device", "add", "--store", store, "--id", "visitor"}, dir);
	// the web console edits content through the gateway under its own token
	const std::string tok_console = run_capture({lodestone, "device", "add", "--store", store,
						     "--id", "console", "--role", "console"},
						    dir);
	const int port = free_port();
	const std::string addr = "127.0.0.1:" + std::to_string(port);
	std::signal(SIGINT, on_signal);
	std::signal(SIGTERM, on_signal);
	Child mq, con;
	std::vector<std::string> gw_args = {lodestoned, "--listen",        addr, "--store", store,
					    "--config", dir + "/site.conf"};
	std::string console_url;
	if (with_console) {
		const int mq_port = free_port();
		{
			std::ofstream c(dir + "/mosquitto.conf");
			c << "# written by lodestone demo\nlistener " << mq_port
			  << " 127.0.0.1\nallow_anonymous true\npersistence false\n"
			  << "log_dest stdout\n";
		}
		mq.start({mosquitto, "-c", dir + "/mosquitto.conf"}, dir + "/mosquitto.log",
			 dir + "/mosquitto.log");
		for (int i = 0; !can_connect(mq_port); i++) {
			if (i > 100 || mq.exited()) {
				throw io::InputError(mosquitto, 0,
						     "did not start: " +
							     slurp(dir + "/mosquitto.log"));
			}
			std::this_thread::sleep_for(std::chrono::milliseconds(50));
		}
		const std::string mq_addr = "127.0.0.1:" + std::to_string(mq_port);
		gw_args.insert(gw_args.end(), {"--mqtt", mq_addr});
		con.start({lodestone, "console", "--mqtt", mq_addr, "--listen", console_listen,
			   "--snapshot", out + "/console.json", "--snapshot-html",
			   out + "/console.html", "--gateway", addr, "--token", tok_console},
			  dir + "/console.out", dir + "/console.log");
		console_url = "http://" + console_listen +
			      "/ (live: open it in a browser; to edit "
			      "content there, the token " +
			      tok_console + ")";
		if (!quiet && !tty) {
			std::printf("console %s\n", console_url.c_str());
		}
	}
	Child gw;
	gw.start(gw_args, dir + "/lodestoned.out", dir + "/lodestoned.log");
	for (int i = 0; !can_connect(port); i++) {
		if (i > 100 || gw.exited()) {
			throw io::InputError(lodestoned, 0,
					     "did not start: " + slurp(dir + "/lodestoned.log"));
		}
		std::this_thread::sleep_for(std::chrono::milliseconds(50));
	}

	const std::string sd = std::to_string(seed);
	std::vector<Act> acts(2);
	acts[0].title = "act 1/2: " + std::to_string(mappers) +
			" phones walk the cafe; lodestoned's sessions build the crowd map";
	acts[0].status = dir + "/act1.status";
	acts[1].title = "act 2/2: a fresh phone starts its app and relocalizes from the map";
	acts[1].status = dir + "/act2.status";
	const std::vector<std::vector<std::string>> cmds = {{lodestone,     "phone",
							     "--connect",   addr,
							     "--token",     tok_mapper,
							     "--device-id", "mapper",
							     "--scenario",  "cafe",
							     "--count",     std::to_string(mappers),
							     "--walker",    "1",
							     "--explore",   "--radio",
							     "--seed",      sd,
							     "--duration",  std::to_string(map_s),
							     "--speed",     std::to_string(speed),
							     "--status",    acts[0].status,
							     "--timeout",   "600",
							     "--quiet"},
							    {lodestone,
							     "phone",
							     "--connect",
							     addr,
							     "--token",
							     tok_visitor,
							     "--device-id",
							     "visitor",
							     "--scenario",
							     "cafe",
							     "--walker",
							     std::to_string(mappers + 1),
							     "--radio",
							     "--seed",
							     sd,
							     "--duration",
							     std::to_string(reloc_s),
							     "--speed",
							     std::to_string(reloc_speed),
							     "--status",
							     acts[1].status,
							     "--timeout",
							     "600",
							     "--quiet"}};

	int rc = 0;
	for (std::size_t k = 0; k < 2 && !g_stop; k++) {
		if (k == 1) {
			// the mappers' last chunks (map.chunk_s 0.5 s) reach a published version
			// (at most every map.publish_s, 2 s) within 2.5 s
			for (int i = 0; i < 30 && !g_stop; i++) {
				std::this_thread::sleep_for(std::chrono::milliseconds(100));
			}
		}
		Child ph;
		ph.start(cmds[k], dir + "/act" + std::to_string(k + 1) + ".out",
			 dir + "/act" + std::to_string(k + 1) + ".err");
		acts[k].started = true;
		bool done = false;
		while (!done && !g_stop) {
			done = ph.exited();
			acts[k].last = lines_of(acts[k].status);
			if (!quiet && tty) {
				screen(stdout, tty, wall_now() - w0, sc, port, dir, console_url,
				       acts, static_cast<int>(k));
			}
			if (!done) {
				std::this_thread::sleep_for(std::chrono::milliseconds(200));
			}
		}
		acts[k].last = lines_of(acts[k].status);
		if (!quiet && !tty) {
			screen(stdout, false, wall_now() - w0, sc, port, dir, console_url, acts,
			       static_cast<int>(k));
		}
		if (g_stop || ph.status() != 0) {
			std::fprintf(stderr, "lodestone demo: act %zu: phone exited %d\n%s", k + 1,
				     ph.status(),
				     slurp(dir + "/act" + std::to_string(k + 1) + ".err").c_str());
			rc = 1;
			break;
		}
	}
	gw.stop();
	if (with_console) {
		// the gateway's last messages (sessions disconnected, its will) reach the console,
		// which writes its last picture when it stops
		std::this_thread::sleep_for(std::chrono::milliseconds(300));
		con.stop();
		mq.stop();
		if (con.status() != 0 && !quiet) {
			std::fprintf(stderr, "lodestone demo: the console exited %d\n%s",
				     con.status(), slurp(dir + "/console.log").c_str());
		}
		std::ofstream f(out + "/console.log");
		f << slurp(dir + "/console.log");
	}
	if (g_stop) {
		std::fprintf(stderr, "lodestone demo: interrupted (temporary files in %s)\n",
			     dir.c_str());
		return 130;
	}

	// the crowd map lodestoned stored, against the world's field
	struct Calibration {
		std::string device;
		double fitted[3], truth[3], error;
	};
	std::vector<Calibration> cals;
	std::uint64_t map_version = 0;
	std::size_t map_cells = 0;
	double map_err_p50 = NAN;
	{
		store::Store st(store, store::Store::Mode::existing);
		session::CrowdMap cm;
		map_version = st.load_map(cm);
		map_cells = cm.cells();
		const MagMap m = cm.snapshot();
		world::World w(sc, seed);
		std::vector<double> errs;
		for (const auto &e : m.entries()) {
			if (e.cell.n <= 0) {
				continue;
			}
			const double x = (e.ix + 0.5) * m.cell_m(), y = (e.iy + 0.5) * m.cell_m();
			const double truth = w.field().direction(
				x, y, 0.5 * (sc.walkers.height_m_min + sc.walkers.height_m_max));
			errs.push_back(std::fabs(std::remainder(
					       std::atan2(e.cell.s, e.cell.c) - truth, 2 * kPi)) *
				       180 / kPi);
		}
		map_err_p50 = errs.empty() ? NAN : world::percentile(errs, 0.5);
		// the device calibrations lodestoned learned, against the phones' residual hard
		// iron: mapper:k is walker k's phone, the visitor walker mappers + 1's
		for (const auto &c : st.device_calibrations()) {
			const std::string &dev = c.device;
			long walker = 0;
			if (dev == "visitor") {
				walker = mappers + 1;
			} else if (dev.rfind("mapper:", 0) == 0) {
				char *end = nullptr;
				walker = std::strtol(dev.c_str() + 7, &end, 10);
				walker = *end == '\0' ? walker : 0;
			}
			if (walker < 1 || walker > mappers + 1) {
				continue;
			}
			const world::Vec3 t = w.phone(static_cast<int>(walker) - 1).hard_iron_ut;
			Calibration k{dev,
				      {c.hard_iron[0], c.hard_iron[1], c.hard_iron[2]},
				      {t.x, t.y, t.z},
				      0};
			for (int i = 0; i < 3; i++) {
				k.error += (k.fitted[i] - k.truth[i]) * (k.fitted[i] - k.truth[i]);
			}
			k.error = std::sqrt(k.error);
			cals.push_back(k);
		}
	}

	// the demo's own summary
	const std::string demo_json = out + "/demo.json";
	{
		std::ofstream f(demo_json);
		char b[256];
		std::snprintf(
			b, sizeof(b),
			"{\n  \"scenario\": \"cafe\", \"seed\": %llu, \"fidelity\": \"radio\", "
			"\"speed\": %g,\n  \"map_version\": %llu, \"map_cells\": %zu, "
			"\"map_error_p50_deg\": %.2f,\n  \"devices\": [\n",
			static_cast<unsigned long long>(seed), speed,
			static_cast<unsigned long long>(map_version), map_cells,
			std::isfinite(map_err_p50) ? map_err_p50 : -1.0);
		f << b;
		bool first = true;
		for (const auto &act : acts) {
			for (const auto &l : act.last) {
				f << (first ? "" : ",\n") << "    " << l;
				first = false;
			}
		}
		f << "\n  ],\n  \"calibrations\": [";
		for (std::size_t i = 0; i < cals.size(); i++) {
			const auto &k = cals[i];
			std::snprintf(
				b, sizeof(b),
				"%s\n    {\"device\": \"%s\", \"fitted_ut\": [%.3f, %.3f, %.3f], "
				"\"truth_ut\": [%.3f, %.3f, %.3f], \"error_ut\": %.3f}",
				i ? "," : "", k.device.c_str(), k.fitted[0], k.fitted[1],
				k.fitted[2], k.truth[0], k.truth[1], k.truth[2], k.error);
			f << b;
		}
		f << (cals.empty() ? "]\n}\n" : "\n  ]\n}\n");
	}
	{
		std::ofstream f(out + "/lodestoned.log");
		f << slurp(dir + "/lodestoned.log");
	}
	const std::string vis = acts[1].last.empty() ? "" : acts[1].last.front();
	if (!quiet) {
		std::printf("\ncrowd map: version %llu, %zu cells of 30 cm, median %.1f° from the "
			    "simulated field\n",
			    static_cast<unsigned long long>(map_version), map_cells, map_err_p50);
		if (cals.empty()) {
			std::printf(
				"device calibrations: none kept (lodestoned.log has each session's "
				"fit and why)\n");
		}
		for (const auto &k : cals) {
			std::printf(
				"device calibration %s: residual hard iron [%.2f, %.2f, %.2f] µT, "
				"the simulated phone's [%.2f, %.2f, %.2f] µT (%.2f µT off)\n",
				k.device.c_str(), k.fitted[0], k.fitted[1], k.fitted[2], k.truth[0],
				k.truth[1], k.truth[2], k.error);
		}
		if (!vis.empty()) {
			std::printf(
				"visitor relocalized: heading %s° off a second after its start, "
				"time to fix (0.5 m, 10°) %s s, location p80 %s m\n",
				field(vis, "acquisition_err_deg").c_str(),
				field(vis, "time_to_fix_s").c_str(),
				field(vis, "location_p80_m").c_str());
		}
	}
	if (!a.has("keep")) {
		for (const char *n :
		     {"deploy.csv", "site.conf", "site.db", "site.db-wal", "site.db-shm", "cmd.out",
		      "cmd.err", "lodestoned.out", "lodestoned.log", "act1.status", "act2.status",
		      "act1.out", "act1.err", "act2.out", "act2.err", "mosquitto.conf",
		      "mosquitto.log", "console.out", "console.log"}) {
			::unlink((dir + "/" + n).c_str());
		}
		::rmdir(dir.c_str());
	} else {
		std::printf("temporary store and logs kept in %s\n", dir.c_str());
	}
	if (rc != 0 || a.has("no-report")) {
		std::printf("demo: %s\n", demo_json.c_str());
		return rc;
	}

	// the report: the paper's evaluation on its two sites (measurement level, one seed; the
	// pooled heading goals need both), the cafe alone and shortened with --quick
	eval::Options o;
	o.scenarios = quick ? std::vector<std::string>{"cafe"}
			    : std::vector<std::string>{"cafe", "office"};
	o.seeds = 1;
	o.first_seed = seed;
	o.time_scale = quick ? 0.3 : 1.0;
	o.max_starts = quick ? 5 : 0;
	eval::Result r;
	{
		Progress prog(
			quick ? "report: lodestone eval --scenario cafe (quick)"
			      : "report: lodestone eval on the cafe and the office, one seed");
		r = eval::run(o, [&](double x) { prog(x); });
	}
	const std::string json = out + "/eval.json", plots = out + "/plots";
	FILE *f = std::fopen(json.c_str(), "w");
	if (!f) {
		throw io::InputError(json, 0, "cannot create");
	}
	eval::write_json(r, o, f);
	std::fclose(f);
	::mkdir(plots.c_str(), 0755);
	f = std::fopen((plots + "/eval-data.json").c_str(), "w");
	if (!f) {
		throw io::InputError(plots + "/eval-data.json", 0, "cannot create");
	}
	eval::write_plot_data(r, f);
	std::fclose(f);
	const bool drawn = draw_plots(plots + "/eval-data.json", plots, true);
	if (!quiet) {
		eval::print_table(r, stdout);
		std::printf("(one seed, one building per site: the goals are judged over ten by "
			    "`make eval`)\n");
	}
	std::printf("\nreport: %s (demo), %s (evaluation)%s%s, %s/lodestoned.log\n",
		    demo_json.c_str(), json.c_str(), drawn ? ", plots in " : "",
		    drawn ? (plots + "/").c_str() : "", out.c_str());
	if (with_console) {
		std::printf("console: its last picture in %s/console.html (open it in a browser), "
			    "the state in %s/console.json\n",
			    out.c_str(), out.c_str());
	}
	std::printf("demo finished in %.0f s\n", wall_now() - w0);
	return drawn ? 0 : 1;
#endif
}

} // namespace lodestone::cli
