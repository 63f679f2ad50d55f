// SPDX-License-Identifier: BSD-3-Clause
#include "service/worker.hpp"

#include <algorithm>
#include <cerrno>
#include <limits>
#include <poll.h>
#include <sys/eventfd.h>
#include <time.h>
#include <unistd.h>

#include "service/log.hpp"
#include "session/recording.hpp"
#include "session/wire.hpp"

namespace lodestone::service
{

namespace
{
void signal_fd(int fd)
{
	const std::uint64_t one = 1;
	ssize_t r;
	do {
		r = ::write(fd, &one, sizeof(one));
	} while (r < 0 && errno == EINTR);
}
} // namespace

Worker::Worker(int index, const ServiceConfig &cfg, MapService &map, StoreWriter &writer,
	       int io_wake)
    : out_(16384), cfg_(cfg), map_(map), writer_(writer), io_wake_(io_wake)
{
	efd_ = eventfd(0, EFD_CLOEXEC | EFD_NONBLOCK);
	if (efd_ < 0) {
		throw std::runtime_error("worker " + std::to_string(index) + ": eventfd failed");
	}
	for (const auto &[k, v] : cfg.estimator_keys) {
		config_text_ += k;
		config_text_ += '=';
		config_text_ += v;
		config_text_ += '\n';
	}
	// the session options that change what the estimator sees
	config_text_ +=
		"session.relay_latency_us=" + std::to_string(cfg.session.relay_latency_us) + "\n";
}

Worker::~Worker()
{
	stop();
	if (efd_ >= 0) {
		::close(efd_);
	}
}

void Worker::start()
{
	thread_ = std::thread([this] { run(); });
}

void Worker::stop()
{
	stop_ = true;
	wake();
	if (thread_.joinable()) {
		thread_.join();
	}
}

void Worker::add(std::shared_ptr<Session> s)
{
	{
		std::lock_guard<std::mutex> lk(add_mu_);
		added_.push_back(std::move(s));
	}
	load_++;
	wake();
}

void Worker::wake()
{
	signal_fd(efd_);
}

double Worker::cpu_s() const noexcept
{
	return static_cast<double>(cpu_ns_.load()) / 1e9;
}

void Worker::put_out(const OutSlot &o, Session &s)
{
	// The I/O thread drains the ring completely once woken: wake it only when the ring was
	// empty (a push onto a non-empty ring is found by the drain already under way).
	const bool was_empty = out_.size() == 0;
	if (!out_.push(o)) {
		s.out_dropped++;
		return;
	}
	if (was_empty) {
		signal_fd(io_wake_);
	}
}

void Worker::record(Session &s, const ls_envelope &env)
{
	if (!session::append_frame(s.w.rec, env)) {
		return;
	}
	if (s.w.rec.size() >= 65536) {
		flush_recording(s, true);
	}
}

void Worker::flush_recording(Session &s, bool force)
{
	if (!s.record || s.w.rec.empty()) {
		return;
	}
	const std::uint64_t now = store::now_us();
	if (!force && now - s.w.rec_flushed_us < 1000000) {
		return;
	}
	s.w.rec_flushed_us = now;
	const std::uint64_t id = s.id;
	const std::uint32_t chunk = s.w.rec_chunk++;
	writer_.post([id, chunk, data = std::move(s.w.rec)](store::Store &st) {
		st.append_recording(id, chunk, data);
	});
	s.w.rec.clear();
}

void Worker::create_core(Session &s)
{
	s.w.map = map_.current(s.w.map_version);
	EstimatorConfig ec = cfg_.estimator;
	ec.mag_device = s.device; // its own calibrations only
	s.w.core =
		std::make_unique<session::SessionCore>(ec, s.beacons, s.w.map.get(), cfg_.session);
	s.w.chunk = std::make_unique<session::ChunkBuilder>(cfg_.map.cell_m);
	s.w.cal = decltype(s.w.cal)(cfg_.map_calibration_observations);
	if (!s.record) {
		return;
	}
	// the recording's header: the session, the map it starts from, its beacons
	map_.post_keep_snapshot(s.w.map_version);
	const std::uint64_t id = s.id;
	const std::uint32_t mv = s.w.map_version;
	const std::string cfgtext = config_text_;
	const std::uint64_t now = store::now_us();
	writer_.post([id, mv, cfgtext, now](store::Store &st) {
		st.put_recording(id, cfgtext, mv, now);
	});
	ls_envelope hello{};
	hello.which_body = lodestone_v1_Envelope_hello_tag;
	hello.body.hello.protocol_version = 1;
	session::copy_str(hello.body.hello.device_id, sizeof(hello.body.hello.device_id),
			  s.device.c_str()); // the device only: a recording never holds a token
	record(s, hello);
	ls_envelope env{};
	env.which_body = lodestone_v1_Envelope_welcome_tag;
	env.body.welcome.protocol_version = 1;
	session::copy_str(env.body.welcome.session_id, sizeof(env.body.welcome.session_id),
			  s.name.c_str());
	env.body.welcome.map_version = mv;
	session::copy_str(env.body.welcome.server, sizeof(env.body.welcome.server),
			  "lodestoned/0.1.0");
	record(s, env);
	for (const auto &b : s.beacons) {
		ls_envelope e{};
		e.which_body = lodestone_v1_Envelope_beacon_info_tag;
		e.body.beacon_info.id = b.id;
		e.body.beacon_info.has_position = true;
		e.body.beacon_info.position.x = static_cast<float>(b.x);
		e.body.beacon_info.position.y = static_cast<float>(b.y);
		e.body.beacon_info.position.z = static_cast<float>(b.z);
		record(s, e);
	}
}

void Worker::flush_chunk(Session &s)
{
	if (!s.w.chunk || s.w.chunk->empty()) {
		return;
	}
	session::MapChunk c;
	c.session = s.id;
	c.device = s.store_device;
	c.device_weight = s.device_weight;
	c.t_start = s.w.chunk->t_start();
	c.seq = ++s.w.chunk_seq;
	c.cells = s.w.chunk->take();
	s.w.cal.forget_rows(); // the next chunk's rows are new rows of the map
	if (cfg_.log_map_chunks) {
		log(Level::info, "map: chunk produced session=%llu seq=%u at_us=%llu",
		    static_cast<unsigned long long>(s.id), c.seq,
		    static_cast<unsigned long long>(store::now_us()));
	}
	map_.post_chunk(std::move(c));
}

void Worker::process(Session &s, const InputSlot &in)
{
	if (!s.w.core) {
		if (s.beacons.empty()) {
			if (!s.w.no_beacons_told) {
				s.w.no_beacons_told = true;
				OutSlot o;
				o.kind = OutSlot::k_no_beacons;
				o.session = s.id;
				o.conn = s.conn.load();
				put_out(o, s);
			}
			return;
		}
		create_core(s);
	}
	ls_envelope env{};
	env.seq = in.seq;
	env.sent_us = in.arrival_us;
	env.which_body = in.kind;
	switch (in.kind) {
	case lodestone_v1_Envelope_vio_tag:
		env.body.vio = in.body.vio;
		break;
	case lodestone_v1_Envelope_mag_tag:
		env.body.mag = in.body.mag;
		break;
	case lodestone_v1_Envelope_range_tag:
		env.body.range = in.body.range;
		break;
	default:
		return;
	}
	if (s.record) {
		record(s, env);
	}
	OutSlot o;
	o.reason = s.w.core->feed(env, o.pose);
	if (o.reason != session::reason_none) {
		o.kind = OutSlot::k_pose;
		o.session = s.id;
		o.conn = s.conn.load();
		o.arrival_us = in.arrival_us;
		session::copy_str(o.pose.device_id, sizeof(o.pose.device_id), s.device.c_str());
		put_out(o, s);
	}
	const PoseOutput p = s.w.core->pose();
	s.w.t_last = p.t;
	const PoseStatus st = s.w.core->status();
	s.status = static_cast<int>(st);
	if (st != s.w.last_status) {
		if (st == PoseStatus::lost) {
			flush_chunk(s);
			map_.post_lost(s.id);
		}
		s.w.last_status = st;
	}
	if (cfg_.map_refresh_on_reinit && st == PoseStatus::lost) {
		// The estimator starts over with the next range: give it the newest map.
		std::uint32_t v = 0;
		auto m = map_.current(v);
		if (v != s.w.map_version) {
			s.w.map = m;
			s.w.map_version = v;
			s.w.core->set_map(m.get());
			if (s.record) {
				map_.post_keep_snapshot(v);
				ls_envelope w{};
				w.which_body = lodestone_v1_Envelope_welcome_tag;
				w.body.welcome.protocol_version = 1;
				session::copy_str(w.body.welcome.session_id,
						  sizeof(w.body.welcome.session_id),
						  s.name.c_str());
				w.body.welcome.map_version = v;
				record(s, w);
			}
		}
	}
	auto obs = s.w.core->take_contributions();
	if (cfg_.map_calibrate) {
		// a row of the map: this chunk's observations in one cell
		for (const auto &o : obs) {
			session::CellKey k =
				std::numeric_limits<session::CellKey>::min(); // nowhere
			(void)session::cell_of(o.x, o.y, cfg_.map.cell_m, k);
			s.w.cal.offer(k, [&] { return session::TimedObservation{p.t, o}; });
		}
	}
	if (cfg_.map_contribute && !obs.empty()) {
		if (s.w.chunk->empty()) {
			s.w.chunk_wall_us = store::now_us();
		}
		for (const auto &x : obs) {
			s.w.chunk->add(x, p.t);
		}
	}
	if (!s.w.chunk->empty() && p.t - s.w.chunk->t_start() >= cfg_.map_chunk_s) {
		flush_chunk(s);
	}
}

bool Worker::serve(Session &s)
{
	InputSlot in;
	int n = 0;
	while (n < kBatch && s.in.pop(in)) {
		process(s, in);
		n++;
	}
	if (s.want_resume.load() && s.in.size() <= s.in.capacity() / 2) {
		s.want_resume = false;
		OutSlot o;
		o.kind = OutSlot::k_resume;
		o.session = s.id;
		o.conn = s.conn.load();
		put_out(o, s);
	}
	return n > 0;
}

void Worker::calibrate(Session &s)
{
	if (!cfg_.map_calibrate || !s.w.core || s.w.cal.items().empty()) {
		return;
	}
	const Estimator &est = s.w.core->estimator();
	DeviceCalibration c;
	if (!est.platform_bias(c.platform_bias)) {
		return; // a phone that does not say how its platform calibrated cannot be matched
	}
	// Fit the whole offset under this platform bias, from the field as the phone read it:
	// what the session applied is put back first, so that the fit's gain is measured against
	// no correction at all.
	double applied[3], back[3];
	est.applied_calibration(applied);
	for (int k = 0; k < 3; k++) {
		back[k] = -applied[k];
	}
	std::vector<session::TimedObservation> &kept = s.w.cal.items();
	if (s.w.cal.stride() > 1) {
		log(Level::info,
		    "session %s: %zu of its %llu map observations kept for its device calibration "
		    "(every %llu-th of each chunk's cell; %llu cells kept none)",
		    s.name.c_str(), kept.size(), static_cast<unsigned long long>(s.w.cal.offered()),
		    static_cast<unsigned long long>(s.w.cal.stride()),
		    static_cast<unsigned long long>(s.w.cal.rows_dropped()));
	}
	std::vector<MagObservation> raw(kept.size());
	const bool put_back = applied[0] != 0 || applied[1] != 0 || applied[2] != 0;
	for (std::size_t i = 0; i < raw.size(); i++) {
		auto &o = kept[i].o;
		if (put_back) {
			o = remove_hard_iron(o, back);
		}
		raw[i] = o;
	}
	const HardIronFit f = fit_hard_iron(raw, cfg_.map.cell_m);
	raw = {};
	const double weakest = std::min({f.info[0], f.info[1], f.info[2]});
	const double gain = f.rms_before > 0 ? 1 - f.rms_after / f.rms_before : 0;
	const unsigned long long corrected = est.counters().mag_map_calibrated;
	// where what it applied came from, when it was not its platform state's own
	const std::string from =
		est.counters().mag_map_calibrated_fallback
			? " (no calibration of its platform state: the mean of its " +
				  std::to_string(est.counters().mag_calibration_fallback_of) +
				  " in others)"
			: std::string();
	if (f.cells < static_cast<std::size_t>(cfg_.map_calibration_min_cells) ||
	    weakest < cfg_.map_calibration_min_information ||
	    !(gain >= cfg_.map_calibration_min_gain)) {
		log(Level::info,
		    "session %s: no device calibration (%zu cells seen turned, information %.0f, "
		    "field residual %.2f -> %.2f uT); it applied [%.2f, %.2f, %.2f] uT to %llu "
		    "samples%s",
		    s.name.c_str(), f.cells, weakest, f.rms_before, f.rms_after, applied[0],
		    applied[1], applied[2], corrected, from.c_str());
		s.w.cal.clear();
		return;
	}
	for (int k = 0; k < 3; k++) {
		c.hard_iron[k] = f.b[k];
	}
	c.observations = static_cast<double>(f.observations);
	log(Level::info,
	    "session %s: hard iron [%.2f, %.2f, %.2f] uT from %zu cells seen turned (field "
	    "residual %.2f -> %.2f uT); it applied [%.2f, %.2f, %.2f] uT to %llu samples%s",
	    s.name.c_str(), f.b[0], f.b[1], f.b[2], f.cells, f.rms_before, f.rms_after, applied[0],
	    applied[1], applied[2], corrected, from.c_str());
	c.device = s.device;
	// The map corrects what this session contributed with the calibration it keeps (its
	// observations are handed over as the phone read them).
	map_.post_calibration(s.id, c, std::move(kept));
	s.w.cal.clear();
}

void Worker::finish(Session &s)
{
	if (s.w.core) {
		// the failure the LOBO score cannot see: ranges that hold the phone against the
		// height prior (a wrong range bias for the site, most often)
		const std::string note =
			height_edge_note(s.w.core->estimator().counters(), cfg_.estimator.height);
		if (!note.empty()) {
			log(Level::info, "session %s: %s", s.name.c_str(), note.c_str());
		}
		// what its phone sent, for an operator asking why a session went wrong
		log(Level::info, "session %s ended: %s", s.name.c_str(),
		    input_summary(s.w.core->estimator().counters()).c_str());
	}
	flush_chunk(s); // first: the calibration recalibrates every contribution, the last too
	calibrate(s);
	flush_recording(s, true);
	map_.post_end(s.id);
	OutSlot o;
	o.kind = OutSlot::k_ended;
	o.session = s.id;
	put_out(o, s);
}

void Worker::run()
{
	std::uint64_t last_tick = 0;
	for (;;) {
		pollfd pfd{efd_, POLLIN, 0};
		(void)::poll(&pfd, 1, 50);
		std::uint64_t v;
		while (::read(efd_, &v, sizeof(v)) > 0) {
		}
		{
			std::lock_guard<std::mutex> lk(add_mu_);
			for (auto &s : added_) {
				sessions_.push_back(std::move(s));
			}
			added_.clear();
		}
		bool any = true;
		while (any) {
			any = false;
			for (auto &s : sessions_) {
				any = serve(*s) || any;
			}
		}
		const std::uint64_t now = store::now_us();
		const bool stopping = stop_.load();
		if (now - last_tick >= 100000 || stopping) {
			last_tick = now;
			const std::uint64_t age =
				static_cast<std::uint64_t>(cfg_.map_chunk_s * 1e6);
			for (auto &s : sessions_) {
				if (s->w.chunk && !s->w.chunk->empty() &&
				    now - s->w.chunk_wall_us >= age) {
					flush_chunk(*s);
				}
				flush_recording(*s, false);
			}
			timespec ts{};
			clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
			cpu_ns_ = static_cast<long long>(ts.tv_sec) * 1000000000ll + ts.tv_nsec;
		}
		for (auto it = sessions_.begin(); it != sessions_.end();) {
			Session &s = **it;
			if ((s.ending.load() || stopping) && s.in.size() == 0) {
				finish(s);
				it = sessions_.erase(it);
				load_--;
			} else {
				++it;
			}
		}
		if (stopping && sessions_.empty()) {
			return;
		}
	}
}

} // namespace lodestone::service
