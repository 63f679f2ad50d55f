// SPDX-License-Identifier: BSD-3-Clause
#include "service/server.hpp"

#include <algorithm>
#include <arpa/inet.h>
#include <cerrno>
#include <csignal>
#include <cstring>
#include <fcntl.h>
#include <map>
#include <netdb.h>
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <sys/epoll.h>
#include <sys/eventfd.h>
#include <sys/random.h>
#include <sys/signalfd.h>
#include <sys/socket.h>
#include <thread>
#include <time.h>
#include <unistd.h>

#include "io/error.hpp"
#include "service/body_json.hpp"
#include "service/host_port.hpp"
#include "service/json_escape.hpp"
#include "service/log.hpp"
#include "session/map_sync.hpp"
#include "session/wire.hpp"

namespace lodestone::service
{

namespace
{

constexpr std::uint64_t kListenTag = 1, kSignalTag = 2, kWakeTag = 3, kConnBase = 16;
constexpr const char *kServer = "lodestoned/0.1.0";
constexpr std::uint64_t kSessionBlock = 10000;

std::uint64_t mono_us()
{
	timespec ts{};
	clock_gettime(CLOCK_MONOTONIC, &ts);
	return static_cast<std::uint64_t>(ts.tv_sec) * 1000000u +
	       static_cast<std::uint64_t>(ts.tv_nsec / 1000);
}

int set_nonblock(int fd)
{
	const int fl = fcntl(fd, F_GETFL, 0);
	return fl < 0 ? -1 : fcntl(fd, F_SETFL, fl | O_NONBLOCK);
}

std::string random_id()
{
	std::uint8_t b[16];
	if (getrandom(b, sizeof(b), 0) != static_cast<ssize_t>(sizeof(b))) {
		const std::uint64_t t = mono_us();
		std::memcpy(b, &t, sizeof(t));
		std::memcpy(b + 8, &t, sizeof(t));
	}
	static const char *d = "0123456789abcdef";
	std::string s;
	for (std::uint8_t x : b) {
		s += d[x >> 4];
		s += d[x & 15];
	}
	return s;
}

} // namespace

// ---- connections -----------------------------------------------------------------------------

struct Server::Conn {
	std::uint64_t id = 0;
	int fd = -1;
	std::string peer;
	std::unique_ptr<TlsConn> tls;
	session::LinkIn link;
	std::vector<std::uint8_t> out;
	std::size_t out_off = 0;
	std::uint32_t out_seq = 0;
	bool want_out = false; ///< EPOLLOUT armed
	bool reading = true;   ///< EPOLLIN armed
	bool closing = false;  ///< close once the output is flushed
	bool dirty = false;    ///< in dirty_
	bool dead = false;

	// after Hello
	std::shared_ptr<Session> session;
	store::Device dev;
	std::string device; ///< full device id
	std::uint32_t caps = 0;
	std::uint64_t hello_deadline_us = 0;

	// backpressure: an input that found its session's ring full, and the bytes after it
	bool stalled = false;
	InputSlot stalled_slot;
	std::vector<std::uint8_t> pending;

	// rate limit (token bucket over messages)
	double tokens = 0;
	std::uint64_t bucket_us = 0;
	std::uint64_t last_rate_error_us = 0;
	std::uint64_t dropped_out = 0;

	std::size_t pending_out() const
	{
		return out.size() - out_off;
	}
};

Server::Conn *Server::conn(std::uint64_t id)
{
	auto it = conns_.find(id);
	return it == conns_.end() || it->second->dead ? nullptr : it->second.get();
}

// ---- set-up ----------------------------------------------------------------------------------

Server::Server(const ServiceConfig &cfg, const ServerOptions &opt) : cfg_(cfg), opt_(opt)
{
	set_log_level(cfg.log_level);
	started_us_ = store::now_us();
	gateway_ = cfg.gateway_id;
	if (gateway_.empty()) {
		char h[256] = {};
		gethostname(h, sizeof(h) - 1);
		gateway_ = h[0] ? h : "gateway";
	}
	if (!cfg.tls_cert.empty()) {
		tls_ = std::make_unique<TlsContext>(cfg.tls_cert, cfg.tls_key);
	}
	// The store: created if missing; beacons from beacons.file first.
	{
		store::Store st(opt.store, store::Store::Mode::create, cfg.store_sync_full);
		if (!cfg.beacons_file.empty()) {
			FILE *f = std::fopen(cfg.beacons_file.c_str(), "r");
			if (!f) {
				throw std::runtime_error("beacons.file " + cfg.beacons_file +
							 ": cannot open");
			}
			char line[512];
			int no = 0, n = 0;
			st.begin();
			while (std::fgets(line, sizeof(line), f)) {
				no++;
				std::vector<std::string_view> fields;
				std::string l(line);
				while (!l.empty() && (l.back() == '\n' || l.back() == '\r')) {
					l.pop_back();
				}
				if (l.empty()) {
					continue;
				}
				io::split_csv(l, fields);
				unsigned long long id = 0;
				double x = 0, y = 0, z = 0;
				if (fields.size() < 4 || !io::parse_uint(fields[0], id) ||
				    !io::parse_double(fields[1], x) ||
				    !io::parse_double(fields[2], y) ||
				    !io::parse_double(fields[3], z) || id > 0xFFFFFFFFull) {
					st.rollback();
					std::fclose(f);
					throw std::runtime_error(cfg.beacons_file + ":" +
								 std::to_string(no) +
								 ": expected id,x,y,z");
				}
				lodestone_v1_BeaconInfo b{};
				b.id = static_cast<std::uint32_t>(id);
				b.has_position = true;
				b.position.x = static_cast<float>(x);
				b.position.y = static_cast<float>(y);
				b.position.z = static_cast<float>(z);
				st.put_beacon(b, store::now_us());
				n++;
			}
			st.commit();
			std::fclose(f);
			log(Level::info, "beacons: %d imported from %s", n,
			    cfg.beacons_file.c_str());
		}
		// Session ids never repeat, even after a kill -9 before the sessions table got
		// them: ids come from blocks reserved (and committed) before any is handed out.
		std::uint64_t reserved = 0;
		if (auto v = st.meta("session_reserved")) {
			reserved = std::stoull(*v);
		}
		next_session_ = std::max(reserved, st.max_session_id()) + 1;
		session_reserved_ = next_session_ + kSessionBlock - 1;
		st.set_meta("session_reserved", std::to_string(session_reserved_));
		for (const auto &a : st.anchors()) {
			content_.load(a);
		}
	}
	read_ = std::make_unique<store::Store>(opt.store, store::Store::Mode::existing);
	writer_ = std::make_unique<StoreWriter>(opt.store, cfg.store_flush_ms, cfg.store_sync_full);
	reload_beacons();
	revoke_seen_us_ = store::now_us();

	wake_fd_ = eventfd(0, EFD_CLOEXEC | EFD_NONBLOCK);
	epoll_fd_ = epoll_create1(EPOLL_CLOEXEC);
	sigset_t set;
	sigemptyset(&set);
	sigaddset(&set, SIGTERM);
	sigaddset(&set, SIGINT);
	signal_fd_ = signalfd(-1, &set, SFD_CLOEXEC | SFD_NONBLOCK);
	if (wake_fd_ < 0 || epoll_fd_ < 0 || signal_fd_ < 0) {
		throw std::runtime_error(std::string("epoll/eventfd/signalfd: ") +
					 std::strerror(errno));
	}

	// Listener.
	std::string host, port;
	split_host_port(opt.listen, host, port);
	addrinfo hints{}, *res = nullptr;
	hints.ai_family = AF_UNSPEC;
	hints.ai_socktype = SOCK_STREAM;
	hints.ai_flags = AI_PASSIVE;
	const int gai =
		getaddrinfo(host.empty() ? nullptr : host.c_str(), port.c_str(), &hints, &res);
	if (gai != 0) {
		throw std::runtime_error("--listen " + opt.listen + ": " + gai_strerror(gai));
	}
	for (addrinfo *a = res; a; a = a->ai_next) {
		const int fd = socket(a->ai_family, a->ai_socktype | SOCK_CLOEXEC, a->ai_protocol);
		if (fd < 0) {
			continue;
		}
		const int one = 1;
		setsockopt(fd, SOL_SOCKET, SO_REUSEADDR, &one, sizeof(one));
		if (bind(fd, a->ai_addr, a->ai_addrlen) == 0 && listen(fd, 512) == 0) {
			listen_fd_ = fd;
			break;
		}
		::close(fd);
	}
	freeaddrinfo(res);
	if (listen_fd_ < 0) {
		throw std::runtime_error("--listen " + opt.listen + ": " + std::strerror(errno));
	}
	set_nonblock(listen_fd_);
	epoll_event ev{};
	ev.events = EPOLLIN;
	ev.data.u64 = kListenTag;
	epoll_ctl(epoll_fd_, EPOLL_CTL_ADD, listen_fd_, &ev);
	ev.data.u64 = kSignalTag;
	epoll_ctl(epoll_fd_, EPOLL_CTL_ADD, signal_fd_, &ev);
	ev.data.u64 = kWakeTag;
	epoll_ctl(epoll_fd_, EPOLL_CTL_ADD, wake_fd_, &ev);

	// MQTT (optional).
	if (!opt.mqtt.empty()) {
		std::string mh, mp;
		split_host_port(opt.mqtt, mh, mp);
		MqttOptions mo;
		mo.host = mh;
		char *end = nullptr;
		const long port = std::strtol(mp.c_str(), &end, 10);
		if (*end != '\0' || port <= 0 || port > 65535) {
			throw std::runtime_error("--mqtt " + opt.mqtt + ": expected HOST:PORT");
		}
		mo.port = static_cast<int>(port);
		mo.client_id = "lodestoned-" + gateway_ + "-" + std::to_string(getpid());
		mo.ca_file = cfg.mqtt_ca;
		mo.cert_file = cfg.mqtt_cert;
		mo.key_file = cfg.mqtt_key;
		mo.username = cfg.mqtt_username;
		mo.password = cfg.mqtt_password;
		mo.will_topic = topic("gateway/" + gateway_ + "/status");
		mo.will_payload =
			"{\"gateway\":\"" + json_escape(gateway_) + "\",\"state\":\"offline\"}";
		mqtt_ = std::make_unique<Mqtt>(
			mo,
			[this] {
				{
					std::lock_guard<std::mutex> lk(task_mu_);
					mqtt_connected_event_ = true;
				}
				const std::uint64_t one = 1;
				(void)!::write(wake_fd_, &one, sizeof(one));
			},
			[this](const std::string &t, const std::vector<std::uint8_t> &p) {
				{
					std::lock_guard<std::mutex> lk(task_mu_);
					if (mqtt_in_.size() < 100000) {
						mqtt_in_.emplace_back(t, p);
					}
				}
				const std::uint64_t one = 1;
				(void)!::write(wake_fd_, &one, sizeof(one));
			});
		if (cfg.mqtt_sync) {
			mqtt_->subscribe(topic("sync/content/+"), 1);
			mqtt_->subscribe(topic("sync/map/+/+"), 1);
			mqtt_->subscribe(topic("sync/cal/+/+"), 1);
		}
	}

	// Threads.
	map_ = std::make_unique<MapService>(
		cfg, *read_, *writer_,
		[this](std::uint64_t v, std::size_t cells, double tw) {
			if (mqtt_) {
				mqtt_->publish(topic("map/version"), map_version_json(v, cells, tw),
					       1, true);
			}
		},
		[this](const session::SegmentState &own) {
			// the state of one of our segments, for the other gateways: published (retained)
			// only once the store has it, so no gateway learns what a crash here loses
			if (!mqtt_ || !cfg_.mqtt_sync) {
				return;
			}
			session::SegmentState st = own;
			st.gateway = gateway_;
			std::vector<std::uint8_t> bytes;
			if (!session::encode_contribution(st, bytes)) {
				log(Level::error,
				    "map: segment %llu does not fit a MapContribution",
				    static_cast<unsigned long long>(st.segment));
				return;
			}
			std::string t =
				topic("sync/map/" + gateway_ + "/" + std::to_string(st.segment));
			writer_->post_after_commit(
				[this, t = std::move(t), bytes = std::move(bytes)] {
					mqtt_->publish(t, bytes.data(), bytes.size(), 1, true);
				});
		},
		[this](const session::CalibrationState &own) {
			// this gateway's calibrations of one device, for the others: retained, and
			// published once the store has them
			if (!mqtt_ || !cfg_.mqtt_sync) {
				return;
			}
			session::CalibrationState st = own;
			st.gateway = gateway_;
			std::vector<std::uint8_t> bytes;
			if (!session::encode_calibrations(st, bytes)) {
				log(Level::error,
				    "map: the calibrations of device %s do not fit a "
				    "DeviceCalibrations",
				    st.device.c_str());
				return;
			}
			std::string t = topic("sync/cal/" + gateway_ + "/" + st.device);
			writer_->post_after_commit(
				[this, t = std::move(t), bytes = std::move(bytes)] {
					mqtt_->publish(t, bytes.data(), bytes.size(), 1, true);
				});
		},
		[this](std::uint64_t segment) {
			// an old tombstone leaves the broker: an empty retained message clears it (in
			// order after the states published before it)
			if (!mqtt_ || !cfg_.mqtt_sync) {
				return;
			}
			std::string t =
				topic("sync/map/" + gateway_ + "/" + std::to_string(segment));
			writer_->post_after_commit([this, t = std::move(t)] {
				mqtt_->publish(t, nullptr, 0, 1, true);
			});
		});
	int nw = cfg.workers > 0 ? cfg.workers
				 : static_cast<int>(std::thread::hardware_concurrency());
	nw = nw < 1 ? 1 : nw;
	for (int i = 0; i < nw; i++) {
		workers_.push_back(std::make_unique<Worker>(i, cfg, *map_, *writer_, wake_fd_));
	}
	writer_->start();
	map_->start();
	for (auto &w : workers_) {
		w->start();
	}
	if (mqtt_) {
		mqtt_->start();
	}
	start_hw_links();
	log(Level::info, "listening on %s%s, store %s, %d workers%s%s", opt.listen.c_str(),
	    tls_ ? " (TLS)" : "", opt.store.c_str(), nw, mqtt_ ? ", MQTT " : "",
	    mqtt_ ? opt.mqtt.c_str() : "");
}

Server::~Server()
{
	if (hw_) {
		std::string j = hw_->stats_json();
		j.pop_back();
		char h[256];
		std::snprintf(h, sizeof(h),
			      "%s\"hid_ranges\": %llu, \"hid_no_session\": %llu, "
			      "\"hid_dropped\": %llu, \"can_healths\": %llu}",
			      j.size() > 1 ? ", " : "",
			      static_cast<unsigned long long>(hid_ranges_),
			      static_cast<unsigned long long>(hid_no_session_),
			      static_cast<unsigned long long>(hid_dropped_),
			      static_cast<unsigned long long>(can_healths_));
		if (log_enabled(Level::info)) {
			log_line(Level::info, ("transports: " + j + h).c_str()); // any length
		}
		hw_.reset(); // stop the transport threads before what they post to goes away
	}
	for (auto &[id, c] : conns_) {
		if (c->fd >= 0) {
			::close(c->fd);
		}
	}
	conns_.clear();
	for (auto &w : workers_) {
		w->stop();
	}
	// let the workers' final outputs go (sessions ended)
	OutSlot o;
	for (auto &w : workers_) {
		while (w->pop_out(o)) {
		}
	}
	if (map_) {
		map_->stop();
	}
	if (writer_) {
		writer_->stop();
	}
	if (mqtt_) {
		mqtt_->publish(topic("gateway/" + gateway_ + "/status"),
			       "{\"gateway\":\"" + json_escape(gateway_) +
				       "\",\"state\":\"offline\"}",
			       1, true);
		mqtt_->stop();
	}
	for (int fd : {listen_fd_, epoll_fd_, signal_fd_, wake_fd_}) {
		if (fd >= 0) {
			::close(fd);
		}
	}
}

// PREFIX/map/version's payload (daemon/README.md, "MQTT")
std::string Server::map_version_json(std::uint64_t version, std::size_t cells,
				     double total_weight) const
{
	char b[256];
	std::snprintf(b, sizeof(b),
		      "{\"version\":%llu,\"cells\":%zu,\"total_weight\":%.3f,\"gateway\":\"%s\","
		      "\"cell_m\":%.6g,\"half_life_days\":%.6g}",
		      static_cast<unsigned long long>(version), cells, total_weight,
		      json_escape(gateway_).c_str(), cfg_.map.cell_m, cfg_.map_half_life_days);
	return b;
}

std::string Server::topic(const std::string &rest) const
{
	return cfg_.mqtt_prefix + "/" + rest;
}

void Server::reload_beacons()
{
	std::vector<BeaconPos> b;
	try {
		beacon_infos_ = read_->beacons();
		for (const auto &x : beacon_infos_) {
			b.push_back({x.id, x.position.x, x.position.y, x.position.z});
		}
	} catch (const store::StoreError &e) {
		log(Level::error, "beacons: %s", e.what());
		return;
	}
	if (b.size() != beacons_.size()) {
		log(Level::info, "beacons: %zu in the store", b.size());
	}
	beacons_ = std::move(b);
	push_beacon_configs();
	publish_beacon_infos(false);
}

// PREFIX/beacon/ID/info, retained: the beacon map as the store holds it, for the web console
// and anything else that draws the floor. Only what changed is published; a beacon taken out
// of the store has its retained message cleared.
void Server::publish_beacon_infos(bool all)
{
	if (!mqtt_) {
		return;
	}
	std::map<std::uint32_t, std::string> now;
	for (const auto &b : beacon_infos_) {
		ls_envelope e{};
		e.which_body = lodestone_v1_Envelope_beacon_info_tag;
		e.body.beacon_info = b;
		now[b.id] = body_json(e);
	}
	for (const auto &[id, j] : now) {
		const auto it = beacon_pub_.find(id);
		if (all || it == beacon_pub_.end() || it->second != j) {
			mqtt_->publish(topic("beacon/" + std::to_string(id) + "/info"), j, 1, true);
		}
	}
	for (const auto &[id, j] : beacon_pub_) {
		if (!now.count(id)) {
			mqtt_->publish(topic("beacon/" + std::to_string(id) + "/info"), "", 1,
				       true);
		}
	}
	beacon_pub_ = std::move(now);
}

// The beacons on CAN get their configuration from the store (position, antenna delays, TDMA
// slot); a changed entry gets a new config_version and is pushed again (service/hw_links.hpp).
void Server::push_beacon_configs()
{
	if (!hw_ || cfg_.can_interface.empty()) {
		return;
	}
	auto c = beacon_configs(beacon_infos_, static_cast<std::uint32_t>(cfg_.can_antenna_delay),
				static_cast<std::uint32_t>(cfg_.can_tdma_slot_us),
				static_cast<std::uint32_t>(cfg_.can_channel));
	bool same = c.size() == pushed_.size();
	for (std::size_t i = 0; same && i < c.size(); i++) {
		same = c[i].id == pushed_[i].id && c[i].config_version == pushed_[i].config_version;
	}
	if (same) {
		return;
	}
	log(Level::info, "can: pushing the configuration of %zu beacon(s)", c.size());
	pushed_ = c;
	hw_->push_configs(std::move(c));
}

void Server::start_hw_links()
{
	HwLinksOptions o;
	o.usb_bridge = cfg_.usb_bridge;
	o.usb_vid = static_cast<std::uint16_t>(cfg_.usb_vid);
	o.usb_pid = static_cast<std::uint16_t>(cfg_.usb_pid);
	o.hid = !cfg_.hid_device.empty();
	o.hid_vid = static_cast<std::uint16_t>(cfg_.hid_vid);
	o.hid_pid = static_cast<std::uint16_t>(cfg_.hid_pid);
	o.hid_path = cfg_.hid_path;
	o.can_interface = cfg_.can_interface;
	o.can_discover = cfg_.can_discover;
	if (!o.usb_bridge && !o.hid && o.can_interface.empty()) {
		return;
	}
	// The USB bridge connects to this listener like any phone (loopback, the bound port).
	sockaddr_storage ss{};
	socklen_t len = sizeof(ss);
	if (getsockname(listen_fd_, reinterpret_cast<sockaddr *>(&ss), &len) == 0) {
		const bool v6 = ss.ss_family == AF_INET6;
		const auto port = ntohs(v6 ? reinterpret_cast<sockaddr_in6 *>(&ss)->sin6_port
					   : reinterpret_cast<sockaddr_in *>(&ss)->sin_port);
		o.daemon = (v6 ? "[::1]:" : "127.0.0.1:") + std::to_string(port);
	}
	auto wake = [this] {
		const std::uint64_t one = 1;
		(void)!::write(wake_fd_, &one, sizeof(one));
	};
	hw_ = std::make_unique<HwLinks>(
		o,
		[this, wake](const lodestone_v1_RangeReport &r) {
			{
				std::lock_guard<std::mutex> lk(task_mu_);
				if (hid_in_.size() >= 4096) {
					hid_dropped_++;
					return;
				}
				hid_in_.push_back(r);
			}
			wake();
		},
		[this, wake](const lodestone_v1_BeaconHealth &h) {
			{
				std::lock_guard<std::mutex> lk(task_mu_);
				health_in_.push_back(h);
			}
			wake();
		});
	log(Level::info, "transports:%s%s%s%s", o.usb_bridge ? " USB phone bridge" : "",
	    o.hid ? " HID tag for " : "", o.hid ? cfg_.hid_device.c_str() : "",
	    o.can_interface.empty() ? "" : (" CAN " + o.can_interface).c_str());
	push_beacon_configs();
}

// A range from the HID tag on the gateway joins the session of `hid.device` as if its phone had
// relayed it (seq 0: the phone did not send it, so no pose of it answers one of its inputs).
void Server::on_hid_range(const lodestone_v1_RangeReport &r)
{
	auto it = by_device_.find(cfg_.hid_device);
	if (it == by_device_.end() || !it->second) {
		hid_no_session_++;
		return;
	}
	Session &s = *it->second;
	InputSlot in;
	in.kind = lodestone_v1_Envelope_range_tag;
	in.seq = 0;
	in.arrival_us = store::now_us();
	in.body.range = r;
	if (!s.in.push(in)) {
		hid_dropped_++;
		return;
	}
	hid_ranges_++;
	inputs_++;
	if (std::find(woken_.begin(), woken_.end(), s.worker) == woken_.end()) {
		woken_.push_back(s.worker);
	}
}

// ---- the loop --------------------------------------------------------------------------------

int Server::run()
{
	epoll_event evs[256];
	for (;;) {
		const int n = epoll_wait(epoll_fd_, evs, 256, 20);
		if (n < 0 && errno != EINTR) {
			log(Level::error, "epoll_wait: %s", std::strerror(errno));
			return 1;
		}
		for (int i = 0; i < n; i++) {
			const std::uint64_t tag = evs[i].data.u64;
			if (tag == kListenTag) {
				accept_all();
			} else if (tag == kSignalTag) {
				signalfd_siginfo si{};
				(void)!::read(signal_fd_, &si, sizeof(si));
				log(Level::info, "signal %u: shutting down", si.ssi_signo);
				for (auto &[id, c] : conns_) {
					flush(*c);
				}
				return 0;
			} else if (tag == kWakeTag) {
				std::uint64_t v;
				while (::read(wake_fd_, &v, sizeof(v)) > 0) {
				}
			} else {
				Conn *c = conn(tag - kConnBase);
				if (!c) {
					continue;
				}
				if (evs[i].events & (EPOLLERR | EPOLLHUP)) {
					if (!(evs[i].events & EPOLLIN)) {
						close_conn(*c, "hang-up");
						continue;
					}
				}
				if (evs[i].events & EPOLLOUT) {
					on_writable(*c);
				}
				if (!c->dead && (evs[i].events & (EPOLLIN | EPOLLHUP | EPOLLERR))) {
					on_readable(*c);
				}
			}
		}
		drain_workers();
		drain_tasks();
		const std::uint64_t now = mono_us();
		if (now - last_tick_us_ >= 100000) {
			last_tick_us_ = now;
			tick();
		}
		// one write per connection per turn, after everything that sends
		for (Conn *c : dirty_) {
			c->dirty = false;
			if (!c->dead) {
				flush(*c);
			}
		}
		dirty_.clear();
		// wake the workers that got input
		for (Worker *w : woken_) {
			w->wake();
		}
		woken_.clear();
		for (std::uint64_t id : to_close_) {
			auto it = conns_.find(id);
			if (it != conns_.end() && it->second->dead) {
				conns_.erase(it);
			}
		}
		to_close_.clear();
	}
}

void Server::accept_all()
{
	for (;;) {
		sockaddr_storage ss{};
		socklen_t len = sizeof(ss);
		const int fd = accept4(listen_fd_, reinterpret_cast<sockaddr *>(&ss), &len,
				       SOCK_NONBLOCK | SOCK_CLOEXEC);
		if (fd < 0) {
			if (errno != EAGAIN && errno != EWOULDBLOCK && errno != EINTR) {
				log(Level::error, "accept: %s", std::strerror(errno));
			}
			return;
		}
		if (conns_.size() >= cfg_.max_connections) {
			refused_++;
			::close(fd);
			continue;
		}
		const int one = 1;
		setsockopt(fd, IPPROTO_TCP, TCP_NODELAY, &one, sizeof(one));
		if (cfg_.conn_sndbuf > 0) {
			const int sb = static_cast<int>(cfg_.conn_sndbuf);
			setsockopt(fd, SOL_SOCKET, SO_SNDBUF, &sb, sizeof(sb));
		}
		auto c = std::make_unique<Conn>();
		c->id = next_conn_++;
		c->fd = fd;
		char host[NI_MAXHOST] = "?", serv[NI_MAXSERV] = "?";
		getnameinfo(reinterpret_cast<sockaddr *>(&ss), len, host, sizeof(host), serv,
			    sizeof(serv), NI_NUMERICHOST | NI_NUMERICSERV);
		c->peer = std::string(host) + ":" + serv;
		if (tls_) {
			c->tls = std::make_unique<TlsConn>(*tls_, fd);
		}
		c->hello_deadline_us =
			mono_us() + static_cast<std::uint64_t>(cfg_.hello_timeout_s * 1e6);
		c->tokens = cfg_.rate_burst;
		c->bucket_us = mono_us();
		epoll_event ev{};
		ev.events = EPOLLIN;
		ev.data.u64 = kConnBase + c->id;
		epoll_ctl(epoll_fd_, EPOLL_CTL_ADD, fd, &ev);
		accepted_++;
		log(Level::debug, "connection %llu from %s", static_cast<unsigned long long>(c->id),
		    c->peer.c_str());
		conns_.emplace(c->id, std::move(c));
	}
}

void Server::arm(Conn &c)
{
	epoll_event ev{};
	ev.events = (c.reading ? EPOLLIN : 0u) | (c.want_out ? EPOLLOUT : 0u);
	ev.data.u64 = kConnBase + c.id;
	epoll_ctl(epoll_fd_, EPOLL_CTL_MOD, c.fd, &ev);
}

void Server::close_conn(Conn &c, const char *why)
{
	if (c.dead) {
		return;
	}
	log(Level::debug, "connection %llu (%s) closed: %s", static_cast<unsigned long long>(c.id),
	    c.device.empty() ? c.peer.c_str() : c.device.c_str(), why);
	c.dead = true;
	epoll_ctl(epoll_fd_, EPOLL_CTL_DEL, c.fd, nullptr);
	c.tls.reset();
	::close(c.fd);
	c.fd = -1;
	auto st = c.link.stats();
	st.messages_dropped_queue += c.dropped_out;
	if (c.session) {
		st.messages_dropped_queue += c.session->out_dropped.exchange(0);
		std::uint64_t expect = c.id;
		if (c.session->conn.compare_exchange_strong(expect, 0)) {
			publish_session_state(*c.session, "disconnected");
		}
		if (mqtt_) {
			ls_envelope e{};
			e.which_body = lodestone_v1_Envelope_stats_tag;
			e.body.stats = st;
			mqtt_->publish(topic("device/" + c.device + "/stats"), body_json(e), 0,
				       false);
		}
	}
	session::add_link_stats(closed_stats_, st);
	to_close_.push_back(c.id);
}

void Server::close_after_flush(Conn &c)
{
	c.closing = true;
	c.reading = false;
	flush(c);
}

// ---- output ----------------------------------------------------------------------------------

void Server::send(Conn &c, ls_envelope &env, bool droppable)
{
	if (c.dead) {
		return;
	}
	const std::size_t cap = cfg_.conn_out_bytes;
	if (droppable && c.pending_out() + LS_FRAME_MAX_LEN > cap) {
		c.dropped_out++;
		return;
	}
	if (c.pending_out() > 4 * cap) {
		close_conn(c, "output stalled");
		return;
	}
	env.seq = ++c.out_seq;
	std::uint8_t buf[LS_FRAME_MAX_LEN];
	std::size_t n = 0;
	if (ls_msg_frame(&env, buf, sizeof(buf), &n) != 0) {
		c.out_seq--;
		log(Level::error, "cannot encode a %s for %s", ls_msg_body_name(env.which_body),
		    c.device.c_str());
		return;
	}
	c.out.insert(c.out.end(), buf, buf + n);
	if (!c.dirty) {
		c.dirty = true;
		dirty_.push_back(&c);
	}
}

void Server::send_error(Conn &c, int code, const std::string &text, std::uint32_t ref_seq)
{
	ls_envelope e{};
	e.which_body = lodestone_v1_Envelope_error_tag;
	e.body.error.code = static_cast<lodestone_v1_ErrorCode>(code);
	session::copy_str(e.body.error.text, sizeof(e.body.error.text), text.c_str());
	e.body.error.ref_seq = ref_seq;
	send(c, e, false);
}

void Server::flush(Conn &c)
{
	while (!c.dead && c.pending_out() > 0) {
		const std::uint8_t *p = c.out.data() + c.out_off;
		const std::size_t n = c.pending_out();
		ssize_t w;
		if (c.tls) {
			w = c.tls->write(p, n);
		} else {
			w = ::send(c.fd, p, n, MSG_NOSIGNAL);
			if (w < 0) {
				w = -errno;
			}
		}
		if (w > 0) {
			c.out_off += static_cast<std::size_t>(w);
			continue;
		}
		if (w == -EAGAIN || w == -EWOULDBLOCK || w == -EINTR) {
			if (w == -EINTR) {
				continue;
			}
			if (!c.want_out) {
				c.want_out = true;
				arm(c);
			}
			return;
		}
		close_conn(c, "write failed");
		return;
	}
	if (c.dead) {
		return;
	}
	c.out.clear();
	c.out_off = 0;
	if (c.want_out) {
		c.want_out = false;
		arm(c);
	}
	if (c.closing) {
		close_conn(c, "closed by the server");
	}
}

void Server::on_writable(Conn &c)
{
	flush(c);
	if (!c.dead && c.tls && c.reading) {
		on_readable(c); // a TLS read may have waited for the socket to be writable
	}
}

// ---- input -----------------------------------------------------------------------------------

void Server::on_readable(Conn &c)
{
	if (!c.reading || c.stalled) {
		return;
	}
	std::uint8_t buf[16384];
	// Plain sockets: a few reads per turn (level-triggered epoll brings us back). TLS: until
	// OpenSSL has nothing buffered, which epoll cannot see.
	for (int round = 0; (c.tls || round < 4) && !c.dead && c.reading && !c.stalled; round++) {
		ssize_t n;
		if (c.tls) {
			n = c.tls->read(buf, sizeof(buf));
			if (n == -EAGAIN) {
				if (c.tls->wants_write() && !c.want_out) {
					c.want_out = true;
					arm(c);
				}
				return;
			}
		} else {
			n = ::recv(c.fd, buf, sizeof(buf), 0);
			if (n < 0) {
				if (errno == EAGAIN || errno == EWOULDBLOCK || errno == EINTR) {
					return;
				}
				n = -errno;
			}
		}
		if (n == 0) {
			close_conn(c, "peer closed");
			return;
		}
		if (n < 0) {
			close_conn(c, "read failed");
			return;
		}
		if (!feed(c, buf, static_cast<std::size_t>(n))) {
			return;
		}
		if (static_cast<std::size_t>(n) < sizeof(buf) && !c.tls) {
			return;
		}
	}
}

// Feed bytes through the link layer; keep what is left when the connection pauses.
bool Server::feed(Conn &c, const std::uint8_t *p, std::size_t n)
{
	const std::size_t used =
		c.link.feed(p, n, [&](session::LinkIn::Verdict v, const ls_envelope &e) {
			return on_frame(c, v, e);
		});
	if (c.dead) {
		return false;
	}
	if (used < n) {
		c.pending.insert(c.pending.end(), p + used, p + n);
		return false;
	}
	return !c.stalled && c.reading;
}

bool Server::rate_ok(Conn &c)
{
	if (cfg_.rate_per_s <= 0) {
		return true;
	}
	const std::uint64_t now = mono_us();
	c.tokens += static_cast<double>(now - c.bucket_us) * 1e-6 * cfg_.rate_per_s;
	c.bucket_us = now;
	if (c.tokens > cfg_.rate_burst) {
		c.tokens = cfg_.rate_burst;
	}
	if (c.tokens >= 1) {
		c.tokens -= 1;
		return true;
	}
	c.link.count_dropped_rate();
	if (now - c.last_rate_error_us >= 1000000) {
		c.last_rate_error_us = now;
		send_error(c, lodestone_v1_ErrorCode_ERROR_RATE_LIMIT,
			   "rate limit: messages are being dropped", 0);
	}
	return false;
}

bool Server::on_frame(Conn &c, int verdict, const ls_envelope &env)
{
	if (c.dead || c.closing) {
		return false;
	}
	if (verdict == session::LinkIn::bad_version) {
		send_error(c, lodestone_v1_ErrorCode_ERROR_VERSION,
			   "this server speaks protocol version 1 (got version " +
				   std::to_string(c.link.last_version()) + ")",
			   0);
		close_after_flush(c);
		return false;
	}
	if (verdict != session::LinkIn::deliver) {
		return true; // counted by the link; no answer (PROTOCOL.md: no oracle)
	}
	if (!c.session) {
		if (env.which_body != lodestone_v1_Envelope_hello_tag) {
			auth_failures_++;
			send_error(c, lodestone_v1_ErrorCode_ERROR_AUTH, "send Hello first",
				   env.seq);
			close_after_flush(c);
			return false;
		}
		return on_hello(c, env);
	}
	switch (env.which_body) {
	case lodestone_v1_Envelope_vio_tag:
	case lodestone_v1_Envelope_mag_tag:
	case lodestone_v1_Envelope_range_tag:
		if (!rate_ok(c)) {
			return true;
		}
		return on_input(c, env);
	case lodestone_v1_Envelope_content_tag:
		if (rate_ok(c)) {
			on_content(c, env);
		}
		return true;
	case lodestone_v1_Envelope_stats_tag:
		if (rate_ok(c)) {
			on_stats_request(c, env);
		}
		return true;
	case lodestone_v1_Envelope_beacon_health_tag:
		if (rate_ok(c)) {
			on_beacon_health(c, env);
		}
		return true;
	case lodestone_v1_Envelope_beacon_info_tag:
		if (rate_ok(c)) {
			on_beacon_info(c, env);
		}
		return true;
	case lodestone_v1_Envelope_error_tag:
		log(Level::debug, "%s reports error %d: %s", c.device.c_str(),
		    static_cast<int>(env.body.error.code), env.body.error.text);
		return true;
	default:
		c.link.count_unsupported();
		return true;
	}
}

bool Server::on_hello(Conn &c, const ls_envelope &env)
{
	const auto &h = env.body.hello;
	if (h.protocol_version != 1) {
		send_error(c, lodestone_v1_ErrorCode_ERROR_VERSION,
			   "this server speaks protocol version 1", env.seq);
		close_after_flush(c);
		return false;
	}
	std::optional<store::Device> d;
	try {
		d = read_->device_by_token(h.token);
	} catch (const store::StoreError &e) {
		log(Level::error, "store: token lookup: %s", e.what());
		send_error(c, lodestone_v1_ErrorCode_ERROR_INTERNAL, "store unavailable", env.seq);
		close_after_flush(c);
		return false;
	}
	if (!d || d->revoked_us != 0) {
		auth_failures_++;
		log(Level::info, "connection from %s: unknown or revoked token", c.peer.c_str());
		send_error(c, lodestone_v1_ErrorCode_ERROR_AUTH, "unknown or revoked token",
			   env.seq);
		close_after_flush(c);
		return false;
	}
	// The device: the token's, or one of its sub-devices "ID:N" (one token, many simulated
	// phones). A name belonging to another device is refused.
	std::string name = h.device_id;
	if (name.empty()) {
		name = d->id;
	} else if (name[0] == ':') {
		name = d->id + name;
	}
	const bool own = store::is_device_or_sub(d->id, name);
	if (!own || name.size() > 32) {
		auth_failures_++;
		send_error(c, lodestone_v1_ErrorCode_ERROR_AUTH,
			   "this token does not belong to device '" + name + "'", env.seq);
		close_after_flush(c);
		return false;
	}
	std::shared_ptr<Session> s;
	auto it = by_device_.find(name);
	if (it != by_device_.end()) {
		s = it->second;
		const std::uint64_t old = s->conn.load();
		if (old != 0 && old != c.id) {
			if (Conn *o = conn(old)) {
				send_error(*o, lodestone_v1_ErrorCode_ERROR_NONE,
					   "replaced by a new connection of this device", 0);
				o->session.reset();
				close_after_flush(*o);
			}
		}
	} else {
		std::size_t subs = 0;
		for (const auto &[dev, x] : by_device_) {
			subs += x->store_device == d->id;
		}
		if (subs >= cfg_.max_sessions_per_token) {
			send_error(c, lodestone_v1_ErrorCode_ERROR_RATE_LIMIT,
				   "too many sessions for this token", env.seq);
			close_after_flush(c);
			return false;
		}
		if (next_session_ > session_reserved_) {
			session_reserved_ += kSessionBlock;
			try {
				read_.reset(); // the reservation needs a writing connection, briefly
				store::Store w(opt_.store, store::Store::Mode::existing);
				w.set_meta("session_reserved", std::to_string(session_reserved_));
			} catch (const store::StoreError &e) {
				log(Level::error, "store: session id reservation: %s", e.what());
			}
			read_ = std::make_unique<store::Store>(opt_.store,
							       store::Store::Mode::existing);
		}
		const std::uint64_t id = next_session_++;
		s = std::make_shared<Session>(id, name, d->id, d->role, d->weight, beacons_,
					      cfg_.session_queue, cfg_.store_record);
		by_device_[name] = s;
		by_id_[id] = s;
		std::uint32_t mv = 0;
		(void)map_->current(mv);
		const bool rec = cfg_.store_record;
		const std::uint64_t now = store::now_us();
		writer_->post([id, name, now, mv, rec](store::Store &st) {
			st.put_session(id, name, now, mv, rec);
		});
		Worker *best = workers_.front().get();
		for (auto &w : workers_) {
			if (w->load() < best->load()) {
				best = w.get();
			}
		}
		s->worker = best;
		best->add(s);
		log(Level::info, "session %s for %s (%s)", s->name.c_str(), name.c_str(),
		    session::role_name(d->role));
	}
	c.session = s;
	c.dev = *d;
	c.device = name;
	c.caps = h.capabilities;
	s->caps = h.capabilities;
	s->conn = c.id;
	ls_envelope w{};
	w.which_body = lodestone_v1_Envelope_welcome_tag;
	w.body.welcome.protocol_version = 1;
	session::copy_str(w.body.welcome.session_id, sizeof(w.body.welcome.session_id),
			  s->name.c_str());
	std::uint32_t mv = 0;
	(void)map_->current(mv);
	w.body.welcome.map_version = mv;
	session::copy_str(w.body.welcome.server, sizeof(w.body.welcome.server), kServer);
	send(c, w, false);
	// the shared content as it stands
	content_.for_each([&](const lodestone_v1_ContentAnchor &a) {
		if (!a.deleted) {
			ls_envelope e{};
			e.which_body = lodestone_v1_Envelope_content_tag;
			e.body.content = a;
			send(c, e, false);
		}
	});
	publish_session_state(*s, "connected");
	return true;
}

bool Server::on_input(Conn &c, const ls_envelope &env)
{
	InputSlot in;
	in.kind = env.which_body;
	in.seq = env.seq;
	in.arrival_us = store::now_us();
	switch (env.which_body) {
	case lodestone_v1_Envelope_vio_tag:
		in.body.vio = env.body.vio;
		break;
	case lodestone_v1_Envelope_mag_tag:
		in.body.mag = env.body.mag;
		break;
	default:
		in.body.range = env.body.range;
		break;
	}
	inputs_++;
	if (c.session->in.push(in)) {
		Worker *w = c.session->worker;
		if (std::find(woken_.begin(), woken_.end(), w) == woken_.end()) {
			woken_.push_back(w);
		}
		return true;
	}
	// The session's ring is full: pause this connection until its worker catches up.
	log(Level::debug, "connection %llu paused: session %s has %zu inputs waiting",
	    static_cast<unsigned long long>(c.id), c.session->name.c_str(), c.session->in.size());
	c.stalled = true;
	c.stalled_slot = in;
	c.reading = false;
	c.session->want_resume = true;
	arm(c);
	return false;
}

void Server::resume(Conn &c)
{
	log(Level::debug, "connection %llu resumed", static_cast<unsigned long long>(c.id));
	if (c.stalled) {
		if (!c.session->in.push(c.stalled_slot)) {
			c.session->want_resume = true;
			return;
		}
		c.stalled = false;
		if (std::find(woken_.begin(), woken_.end(), c.session->worker) == woken_.end()) {
			woken_.push_back(c.session->worker);
		}
	}
	// The bytes not taken, and the frames the decoder still holds (an empty feed drains it):
	// the phone may be waiting for answers and send nothing more.
	std::vector<std::uint8_t> p;
	p.swap(c.pending);
	c.reading = true;
	if (!feed(c, p.data(), p.size())) {
		if (!c.dead && !c.stalled && !c.closing) {
			arm(c);
		}
		return;
	}
	if (!c.dead && !c.closing) {
		c.reading = true;
		arm(c);
	}
}

void Server::on_content(Conn &c, const ls_envelope &env)
{
	auto r =
		content_.edit(env.body.content, c.device, c.dev.role, store::now_us(), random_id());
	switch (r.code) {
	case session::ContentBook::accepted: {
		const auto a = r.state;
		writer_->post([a](store::Store &st) { st.put_anchor(a); });
		broadcast_content(a);
		publish_content(a, true);
		log(Level::debug, "content %s v%u by %s", a.id, a.version, c.device.c_str());
		break;
	}
	case session::ContentBook::conflict: {
		send_error(c, lodestone_v1_ErrorCode_ERROR_CONFLICT, r.why, env.seq);
		ls_envelope e{};
		e.which_body = lodestone_v1_Envelope_content_tag;
		e.body.content = r.state;
		send(c, e, false);
		break;
	}
	case session::ContentBook::permission:
		send_error(c, lodestone_v1_ErrorCode_ERROR_PERMISSION, r.why, env.seq);
		break;
	case session::ContentBook::not_found:
		send_error(c, lodestone_v1_ErrorCode_ERROR_NOT_FOUND, r.why, env.seq);
		break;
	case session::ContentBook::invalid:
		send_error(c, lodestone_v1_ErrorCode_ERROR_MALFORMED, r.why, env.seq);
		break;
	}
}

void Server::on_stats_request(Conn &c, const ls_envelope &)
{
	ls_envelope e{};
	e.which_body = lodestone_v1_Envelope_stats_tag;
	e.body.stats = c.link.stats();
	if (c.session) {
		c.dropped_out += c.session->out_dropped.exchange(0);
	}
	e.body.stats.messages_dropped_queue += c.dropped_out;
	send(c, e, false);
}

void Server::on_beacon_health(Conn &c, const ls_envelope &env)
{
	const bool allowed = (c.caps & lodestone_v1_Capability_CAPABILITY_BEACON) ||
			     c.dev.role != session::Role::phone;
	if (!allowed) {
		c.link.count_unsupported();
		send_error(c, lodestone_v1_ErrorCode_ERROR_PERMISSION,
			   "beacon health needs the beacon capability", env.seq);
		return;
	}
	record_beacon_health(env.body.beacon_health);
}

// Health from a TCP-connected beacon or from the CAN backbone: the store, and MQTT
// lodestone/beacon/ID/health (retained).
void Server::record_beacon_health(const lodestone_v1_BeaconHealth &h)
{
	const std::uint64_t now = store::now_us();
	writer_->post([h, now](store::Store &st) { st.put_beacon_health(h, now); });
	if (mqtt_) {
		ls_envelope e{};
		e.which_body = lodestone_v1_Envelope_beacon_health_tag;
		e.body.beacon_health = h;
		mqtt_->publish(topic("beacon/" + std::to_string(h.id) + "/health"), body_json(e), 0,
			       true);
	}
}

void Server::on_beacon_info(Conn &c, const ls_envelope &env)
{
	if (c.dev.role != session::Role::admin) {
		c.link.count_unsupported();
		send_error(c, lodestone_v1_ErrorCode_ERROR_PERMISSION,
			   "only an admin token changes the beacon map", env.seq);
		return;
	}
	const auto b = env.body.beacon_info;
	const std::uint64_t now = store::now_us();
	writer_->post([b, now](store::Store &st) { st.put_beacon(b, now); });
	bool found = false;
	for (auto &x : beacons_) {
		if (x.id == b.id) {
			x = {b.id, b.position.x, b.position.y, b.position.z};
			found = true;
		}
	}
	if (!found) {
		beacons_.push_back({b.id, b.position.x, b.position.y, b.position.z});
	}
}

// ---- from the workers ------------------------------------------------------------------------

void Server::drain_workers()
{
	OutSlot o;
	for (auto &w : workers_) {
		int n = 0;
		while (n < 65536 && w->pop_out(o)) {
			on_out(o);
			n++;
		}
	}
}

void Server::on_out(const OutSlot &o)
{
	switch (o.kind) {
	case OutSlot::k_pose: {
		poses_++;
		Conn *c = conn(o.conn);
		if (c && c->session && c->session->id == o.session &&
		    (c->caps & lodestone_v1_Capability_CAPABILITY_POSE || c->caps == 0)) {
			ls_envelope e{};
			e.which_body = lodestone_v1_Envelope_pose_tag;
			e.body.pose = o.pose;
			send(*c, e, true);
		}
		if (mqtt_ && cfg_.mqtt_pose_hz > 0) {
			const std::uint64_t now = mono_us();
			auto &last = mqtt_pose_us_[o.session];
			if ((o.reason & session::reason_status) ||
			    now - last >= static_cast<std::uint64_t>(1e6 / cfg_.mqtt_pose_hz)) {
				last = now;
				ls_envelope e{};
				e.which_body = lodestone_v1_Envelope_pose_tag;
				e.body.pose = o.pose;
				mqtt_->publish(
					topic(std::string("device/") + o.pose.device_id + "/pose"),
					body_json(e), 0, false);
			}
		}
		break;
	}
	case OutSlot::k_resume: {
		auto it = by_id_.find(o.session);
		if (it == by_id_.end()) {
			break;
		}
		if (Conn *c = conn(it->second->conn.load())) {
			resume(*c);
		}
		break;
	}
	case OutSlot::k_no_beacons:
		if (Conn *c = conn(o.conn)) {
			send_error(*c, lodestone_v1_ErrorCode_ERROR_UNSUPPORTED,
				   "no beacons in this gateway's store: `lodestone beacon import`",
				   0);
		}
		break;
	case OutSlot::k_ended: {
		const std::uint64_t id = o.session;
		const std::uint64_t now = store::now_us();
		writer_->post([id, now](store::Store &st) { st.end_session(id, now); });
		mqtt_pose_us_.erase(id);
		break;
	}
	}
}

// ---- MQTT and periodic work ------------------------------------------------------------------

void Server::drain_tasks()
{
	std::deque<std::pair<std::string, std::vector<std::uint8_t>>> in;
	std::deque<lodestone_v1_RangeReport> ranges;
	std::deque<lodestone_v1_BeaconHealth> healths;
	bool connected = false;
	{
		std::lock_guard<std::mutex> lk(task_mu_);
		in.swap(mqtt_in_);
		ranges.swap(hid_in_);
		healths.swap(health_in_);
		connected = mqtt_connected_event_;
		mqtt_connected_event_ = false;
	}
	if (connected) {
		on_mqtt_connected();
	}
	for (const auto &[t, p] : in) {
		on_mqtt_message(t, p);
	}
	for (const auto &r : ranges) {
		on_hid_range(r);
	}
	for (const auto &h : healths) {
		can_healths_++;
		record_beacon_health(h);
	}
}

void Server::on_mqtt_connected()
{
	mqtt_->publish(topic("gateway/" + gateway_ + "/status"),
		       "{\"gateway\":\"" + json_escape(gateway_) + "\",\"state\":\"online\"}", 1,
		       true);
	const auto st = map_->stats();
	mqtt_->publish(topic("map/version"),
		       map_version_json(st.version, st.cells, st.total_weight), 1, true);
	publish_beacon_infos(true);
	content_.for_each([&](const lodestone_v1_ContentAnchor &a) { publish_content(a, true); });
	if (cfg_.mqtt_sync) {
		// What was published while the broker was away was dropped, and a broker that
		// restarted without persistence holds nothing: hear back what it still holds of ours
		// (retained, delivered on subscribing), then republish the rest (tick()).
		sync_settling_ = true;
		sync_held_ = {};
		sync_settle_until_us_ =
			mono_us() + static_cast<std::uint64_t>(cfg_.mqtt_sync_settle_s * 1e6);
	}
}

void Server::on_mqtt_map(const std::string &t, const std::vector<std::uint8_t> &p)
{
	// PREFIX/sync/map/GATEWAY/SEGMENT; an empty payload clears a retained message
	if (p.empty()) {
		return;
	}
	session::SegmentState st;
	if (!session::decode_contribution(p.data(), p.size(), st)) {
		map_sync_bad_++;
		log(Level::error, "mqtt: %s: not a MapContribution", t.c_str());
		return;
	}
	if (st.gateway == gateway_) {
		// our own: retained on the broker (heard after a connect), or back through a bridge
		map_sync_echoes_++;
		if (sync_settling_ &&
		    t == topic("sync/map/" + gateway_ + "/" + std::to_string(st.segment))) {
			auto &r = sync_held_.segments[st.segment];
			r = r > st.revision ? r : st.revision;
		}
		return;
	}
	if (t != topic("sync/map/" + st.gateway + "/" + std::to_string(st.segment))) {
		map_sync_bad_++;
		log(Level::error, "mqtt: %s: MapContribution of gateway %s segment %llu", t.c_str(),
		    st.gateway.c_str(), static_cast<unsigned long long>(st.segment));
		return;
	}
	map_sync_in_++;
	map_->post_remote(std::move(st));
}

void Server::on_mqtt_calibrations(const std::string &t, const std::vector<std::uint8_t> &p)
{
	// PREFIX/sync/cal/GATEWAY/DEVICE; an empty payload clears a retained message
	if (p.empty()) {
		return;
	}
	session::CalibrationState st;
	if (!session::decode_calibrations(p.data(), p.size(), st)) {
		map_sync_bad_++;
		log(Level::error, "mqtt: %s: not a DeviceCalibrations", t.c_str());
		return;
	}
	if (st.gateway == gateway_) {
		map_sync_echoes_++;
		if (sync_settling_ && t == topic("sync/cal/" + gateway_ + "/" + st.device)) {
			auto &r = sync_held_.calibrations[st.device];
			r = r > st.revision ? r : st.revision;
		}
		return;
	}
	if (t != topic("sync/cal/" + st.gateway + "/" + st.device)) {
		map_sync_bad_++;
		log(Level::error, "mqtt: %s: DeviceCalibrations of gateway %s device %s", t.c_str(),
		    st.gateway.c_str(), st.device.c_str());
		return;
	}
	// a device revoked here uses nothing another gateway says of it (its token is dead here,
	// and its calibration would only be matched, by platform bias, to some other phone)
	const auto d = read_->device(st.device.substr(0, st.device.find(':')));
	if (d && d->revoked_us != 0) {
		log(Level::debug, "mqtt: %s: device %s is revoked here", t.c_str(),
		    st.device.c_str());
		return;
	}
	map_sync_in_++;
	map_->post_remote_calibrations(std::move(st));
}

void Server::on_mqtt_message(const std::string &t, const std::vector<std::uint8_t> &p)
{
	if (t.rfind(topic("sync/map/"), 0) == 0) {
		on_mqtt_map(t, p);
		return;
	}
	if (t.rfind(topic("sync/cal/"), 0) == 0) {
		on_mqtt_calibrations(t, p);
		return;
	}
	const std::string prefix = topic("sync/content/");
	if (t.rfind(prefix, 0) != 0 || p.empty()) {
		return;
	}
	ls_envelope env;
	if (ls_msg_decode(p.data(), p.size(), &env) != 0 ||
	    env.which_body != lodestone_v1_Envelope_content_tag) {
		log(Level::error, "mqtt: %s: not a content envelope", t.c_str());
		return;
	}
	const auto a = env.body.content;
	if (!content_.merge(a)) {
		return;
	}
	writer_->post([a](store::Store &st) { st.put_anchor(a); });
	broadcast_content(a);
	publish_content(a, false);
	log(Level::debug, "content %s v%u from another gateway", a.id, a.version);
}

void Server::broadcast_content(const lodestone_v1_ContentAnchor &a)
{
	for (auto &[id, c] : conns_) {
		if (!c->dead && c->session) {
			ls_envelope e{};
			e.which_body = lodestone_v1_Envelope_content_tag;
			e.body.content = a;
			send(*c, e, false);
		}
	}
}

void Server::publish_content(const lodestone_v1_ContentAnchor &a, bool sync)
{
	if (!mqtt_) {
		return;
	}
	ls_envelope e{};
	e.which_body = lodestone_v1_Envelope_content_tag;
	e.body.content = a;
	mqtt_->publish(topic(std::string("content/") + a.id), body_json(e), 1, true);
	if (sync && cfg_.mqtt_sync) {
		std::uint8_t buf[LS_FRAME_MAX_PAYLOAD];
		std::size_t n = 0;
		if (ls_msg_encode(&e, buf, sizeof(buf), &n) == 0) {
			mqtt_->publish(topic(std::string("sync/content/") + a.id), buf, n, 1, true);
		}
	}
}

void Server::publish_session_state(const Session &s, const char *state)
{
	if (!mqtt_) {
		return;
	}
	// The Hello's capability bits by name (proto/lodestone.proto, enum Capability), so a page
	// can tell a phone that has no pose yet from a console that will never send one.
	static constexpr std::pair<std::uint32_t, const char *> kCaps[] = {
		{lodestone_v1_Capability_CAPABILITY_VIO, "vio"},
		{lodestone_v1_Capability_CAPABILITY_MAG, "mag"},
		{lodestone_v1_Capability_CAPABILITY_RANGES, "ranges"},
		{lodestone_v1_Capability_CAPABILITY_CONTENT, "content"},
		{lodestone_v1_Capability_CAPABILITY_POSE, "pose"},
		{lodestone_v1_Capability_CAPABILITY_BEACON, "beacon"},
	};
	std::string caps;
	for (const auto &[bit, name] : kCaps) {
		if ((s.caps & bit) != 0) {
			caps += std::string(caps.empty() ? "\"" : ",\"") + name + "\"";
		}
	}
	const std::string j = "{\"device\":\"" + json_escape(s.device) + "\",\"session\":\"" +
			      s.name + "\",\"state\":\"" + state + "\",\"gateway\":\"" +
			      json_escape(gateway_) + "\",\"role\":\"" +
			      session::role_name(s.role) + "\",\"capabilities\":[" + caps + "]}";
	mqtt_->publish(topic("device/" + s.device + "/session"), j, 1, true);
}

void Server::publish_device_stats(Conn &c)
{
	ls_envelope e{};
	e.which_body = lodestone_v1_Envelope_stats_tag;
	e.body.stats = c.link.stats();
	if (c.session) {
		c.dropped_out += c.session->out_dropped.exchange(0);
	}
	e.body.stats.messages_dropped_queue += c.dropped_out;
	mqtt_->publish(topic("device/" + c.device + "/stats"), body_json(e), 0, false);
}

void Server::publish_gateway_stats()
{
	lodestone_v1_LinkStats all = closed_stats_;
	std::size_t authed = 0;
	for (auto &[id, c] : conns_) {
		if (!c->dead) {
			session::add_link_stats(all, c->link.stats());
			authed += c->session ? 1 : 0;
		}
	}
	double cpu = 0;
	for (auto &w : workers_) {
		cpu += w->cpu_s();
	}
	const auto ms = map_->stats();
	const auto &cc = content_.counters();
	ls_envelope e{};
	e.which_body = lodestone_v1_Envelope_stats_tag;
	e.body.stats = all;
	char b[1536];
	std::snprintf(b, sizeof(b),
		      "{\"gateway\":\"%s\",\"uptime_s\":%.1f,\"connections\":%zu,\"devices\":%zu,"
		      "\"sessions\":%zu,\"inputs\":%llu,\"poses\":%llu,\"auth_failures\":%llu,"
		      "\"worker_cpu_s\":%.3f,\"map_version\":%llu,\"map_cells\":%zu,"
		      "\"sessions_inconsistent\":%llu,\"content_anchors\":%zu,"
		      "\"content_conflicts\":%llu,\"content_remote_conflicts\":%llu,"
		      "\"map_sync_in\":%llu,\"map_sync_echoes\":%llu,\"map_sync_bad\":%llu,"
		      "\"map_remote_applied\":%llu,\"map_remote_stale\":%llu,"
		      "\"map_remote_rejected\":%llu,\"map_calibrations\":%zu,"
		      "\"map_sync_republished\":%llu,\"map_sync_broker_held\":%llu,"
		      "\"map_sync_retracted\":%llu,\"link\":",
		      json_escape(gateway_).c_str(),
		      static_cast<double>(store::now_us() - started_us_) / 1e6, conns_.size(),
		      authed, by_id_.size(), static_cast<unsigned long long>(inputs_),
		      static_cast<unsigned long long>(poses_),
		      static_cast<unsigned long long>(auth_failures_), cpu,
		      static_cast<unsigned long long>(ms.version), ms.cells,
		      static_cast<unsigned long long>(ms.counters.sessions_inconsistent),
		      content_.size(), static_cast<unsigned long long>(cc.conflicts),
		      static_cast<unsigned long long>(cc.remote_conflicts),
		      static_cast<unsigned long long>(map_sync_in_),
		      static_cast<unsigned long long>(map_sync_echoes_),
		      static_cast<unsigned long long>(map_sync_bad_),
		      static_cast<unsigned long long>(ms.counters.remote_applied),
		      static_cast<unsigned long long>(ms.counters.remote_stale),
		      static_cast<unsigned long long>(ms.counters.remote_rejected), ms.calibrations,
		      static_cast<unsigned long long>(ms.republished),
		      static_cast<unsigned long long>(ms.broker_held),
		      static_cast<unsigned long long>(ms.retracted));
	std::string tr;
	if (hw_) {
		tr = ",\"transports\":" + hw_->stats_json();
		char h[256];
		std::snprintf(h, sizeof(h),
			      ",\"hid_ranges\":%llu,\"hid_no_session\":%llu,\"hid_dropped\":%llu,"
			      "\"can_healths\":%llu",
			      static_cast<unsigned long long>(hid_ranges_),
			      static_cast<unsigned long long>(hid_no_session_),
			      static_cast<unsigned long long>(hid_dropped_),
			      static_cast<unsigned long long>(can_healths_));
		tr += h;
	}
	mqtt_->publish(topic("gateway/" + gateway_ + "/stats"),
		       std::string(b) + body_json(e) + tr + "}", 0, false);
}

void Server::end_session(const std::shared_ptr<Session> &s)
{
	by_device_.erase(s->device);
	by_id_.erase(s->id);
	s->ending = true;
	publish_session_state(*s, "ended");
	log(Level::info, "session %s of %s ended", s->name.c_str(), s->device.c_str());
}

void Server::poll_revocations()
{
	std::vector<store::Device> devs;
	try {
		devs = read_->devices();
	} catch (const store::StoreError &e) {
		log(Level::error, "store: %s", e.what());
		return;
	}
	std::uint64_t newest = revoke_seen_us_;
	for (const auto &d : devs) {
		if (d.revoked_us == 0 || d.revoked_us <= revoke_seen_us_) {
			continue;
		}
		newest = std::max(newest, d.revoked_us);
		log(Level::info, "device %s revoked: closing its sessions", d.id.c_str());
		for (auto &[id, c] : conns_) {
			if (!c->dead && c->session && c->session->store_device == d.id) {
				send_error(*c, lodestone_v1_ErrorCode_ERROR_AUTH, "token revoked",
					   0);
				close_after_flush(*c);
			}
		}
		std::vector<std::shared_ptr<Session>> ss;
		for (auto &[dev, s] : by_device_) {
			if (s->store_device == d.id) {
				ss.push_back(s);
			}
		}
		for (auto &s : ss) {
			end_session(s);
		}
		map_->post_revoke(d.id);
	}
	revoke_seen_us_ = newest;
}

void Server::tick()
{
	const std::uint64_t now = mono_us();
	const std::uint64_t wall = store::now_us();
	// Hello deadlines, lingering sessions.
	for (auto &[id, c] : conns_) {
		if (!c->dead && !c->session && !c->closing && now > c->hello_deadline_us) {
			send_error(*c, lodestone_v1_ErrorCode_ERROR_AUTH, "no Hello in time", 0);
			close_after_flush(*c);
		}
	}
	std::vector<std::shared_ptr<Session>> expired;
	auto &idle_since = idle_since_;
	for (auto &[id, s] : by_id_) {
		if (s->conn.load() != 0) {
			idle_since.erase(id);
			continue;
		}
		auto [it, fresh] = idle_since.emplace(id, now);
		if (!fresh && now - it->second >= static_cast<std::uint64_t>(cfg_.linger_s * 1e6)) {
			expired.push_back(s);
		}
	}
	for (auto &s : expired) {
		idle_since.erase(s->id);
		end_session(s);
	}
	if (sync_settling_ && now >= sync_settle_until_us_) {
		sync_settling_ = false;
		log(Level::info,
		    "mqtt: the broker holds %zu of our map segment states and %zu device "
		    "calibrations; republishing what it lacks",
		    sync_held_.segments.size(), sync_held_.calibrations.size());
		map_->post_republish(std::move(sync_held_));
		sync_held_ = {};
	}
	if (now - last_revoke_poll_us_ >= 1000000) {
		last_revoke_poll_us_ = now;
		poll_revocations();
	}
	if (now - last_beacons_us_ >= 5000000) {
		last_beacons_us_ = now;
		reload_beacons();
	}
	if (mqtt_ && now - last_stats_us_ >= static_cast<std::uint64_t>(cfg_.mqtt_stats_s * 1e6)) {
		last_stats_us_ = now;
		for (auto &[id, c] : conns_) {
			if (!c->dead && c->session) {
				publish_device_stats(*c);
			}
		}
	}
	if (mqtt_ && now - last_gw_stats_us_ >= 5000000) {
		last_gw_stats_us_ = now;
		publish_gateway_stats();
	}
	(void)wall;
}

} // namespace lodestone::service
