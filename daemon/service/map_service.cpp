// SPDX-License-Identifier: BSD-3-Clause
#include "service/map_service.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>

#include "core/fixed.hpp"
#include "service/log.hpp"

namespace lodestone::service
{

MapService::MapService(const ServiceConfig &cfg, store::Store &st, StoreWriter &writer,
		       OnVersion on_version, OnContribution on_contribution,
		       OnCalibrations on_calibrations, OnRetract on_retract)
    : cfg_(cfg), writer_(writer), on_version_(std::move(on_version)),
      on_contribution_(std::move(on_contribution)), on_calibrations_(std::move(on_calibrations)),
      on_retract_(std::move(on_retract)), map_(cfg.map)
{
	version_ = st.load_map(map_);
	// Tombstones that expired before this start were taken off the broker then (one the
	// broker still holds is retracted when the first connect hears it back).
	for (std::uint64_t id : expired_tombstones(store::now_us())) {
		retracted_.insert(id);
	}
	published_changes_ = map_.changes();
	cals_ = st.device_calibrations();
	for (auto &r : st.remote_calibrations()) {
		auto &rs = remote_[{r.origin, r.c.device}];
		rs.gateway = r.origin;
		rs.device = r.c.device;
		rs.revision = r.revision;
		rs.slots.push_back(r.c);
	}
	auto m = snapshot();
	m->set_version(version_);
	snap_version_ = static_cast<std::uint32_t>(version_);
	snap_ = m->cells() > 0 ? std::shared_ptr<const MagMap>(m) : nullptr;
	stats_ = {version_, map_.cells(), map_.total_weight(), map_.counters(),
		  m->calibrations().size()};
	// open segments of the previous run are closed now
	const auto d = map_.take_delta();
	if (!d.empty()) {
		const std::size_t cells = map_.cells();
		const double tw = map_.total_weight();
		writer_.post([d, cells, tw](store::Store &s) {
			s.apply_map_delta(d, 0, cells, tw, store::now_us());
		});
	}
	log(Level::info,
	    "map: version %llu, %zu cells, weight %.1f, %zu device calibrations (%zu devices' "
	    "from other gateways)",
	    static_cast<unsigned long long>(version_), map_.cells(), map_.total_weight(),
	    cals_.size(), remote_.size());
}

namespace
{
/// How far apart two fits' residuals lie [µT]; past the match radius the residual changed.
double residual_distance(const DeviceCalibration &a, const DeviceCalibration &b)
{
	return std::sqrt(platform_bias_d2(a.hard_iron, b.hard_iron));
}

/// Whether @p c is a fit of @p device under the calibration state of @p platform_bias.
bool same_state(const DeviceCalibration &c, const std::string &device,
		const double platform_bias[3], double reach_ut)
{
	return c.device == device &&
	       platform_bias_d2(c.platform_bias, platform_bias) <= reach_ut * reach_ut;
}
} // namespace

std::vector<DeviceCalibration> merge_calibrations(
	const std::vector<DeviceCalibration> &own,
	const std::map<std::pair<std::string, std::string>, session::CalibrationState> &remote,
	double reach_ut)
{
	auto all = own;
	for (const auto &[key, rs] : remote) {
		for (const auto &c : rs.slots) {
			DeviceCalibration *same = nullptr;
			double best = reach_ut * reach_ut;
			for (auto &o : all) {
				const double d2 =
					platform_bias_d2(o.platform_bias, c.platform_bias);
				if (o.device == c.device && d2 <= best) {
					best = d2;
					same = &o;
				}
			}
			if (!same) {
				all.push_back(c);
				continue;
			}
			if (residual_distance(*same, c) > reach_ut) {
				// The residual changed between the two fits (a magnetic case put on or
				// taken off): an average would fit neither, and the older one is what
				// the phone was before. The newer residual holds.
				if (c.since_us > same->since_us) {
					*same = c;
				}
				continue;
			}
			const double f = c.observations / (same->observations + c.observations);
			for (int k = 0; k < 3; k++) {
				same->hard_iron[k] += f * (c.hard_iron[k] - same->hard_iron[k]);
				same->platform_bias[k] +=
					f * (c.platform_bias[k] - same->platform_bias[k]);
			}
			same->observations += c.observations;
			same->since_us = std::max(same->since_us, c.since_us);
		}
	}
	return all;
}

std::uint64_t
fit_since(const std::vector<DeviceCalibration> &own,
	  const std::map<std::pair<std::string, std::string>, session::CalibrationState> &remote,
	  const std::string &device, const double platform_bias[3], double reach_ut,
	  std::uint64_t now_us)
{
	std::uint64_t since = now_us;
	auto after = [&](const DeviceCalibration &c) {
		if (same_state(c, device, platform_bias, reach_ut) && c.since_us >= since) {
			// (saturating: a time at the end of the range stays there, not 0, "not known")
			since = c.since_us == UINT64_MAX ? c.since_us : c.since_us + 1;
		}
	};
	for (const auto &c : own) {
		after(c);
	}
	for (const auto &[key, rs] : remote) {
		for (const auto &c : rs.slots) {
			after(c);
		}
	}
	return since;
}

bool outranked(
	const DeviceCalibration &fit,
	const std::map<std::pair<std::string, std::string>, session::CalibrationState> &remote,
	double reach_ut)
{
	for (const auto &[key, rs] : remote) {
		for (const auto &c : rs.slots) {
			if (same_state(c, fit.device, fit.platform_bias, reach_ut) &&
			    residual_distance(c, fit) > reach_ut && c.since_us > fit.since_us) {
				return true;
			}
		}
	}
	return false;
}

std::shared_ptr<MagMap> MapService::snapshot() const
{
	auto m = std::make_shared<MagMap>(map_.snapshot());
	for (const auto &c :
	     merge_calibrations(cals_, remote_, cfg_.estimator.mag_calibration_match_ut)) {
		m->add_calibration(c);
	}
	return m;
}

MapService::~MapService()
{
	stop();
}

void MapService::start()
{
	thread_ = std::thread([this] { run(); });
}

void MapService::stop()
{
	{
		std::lock_guard<std::mutex> lk(mu_);
		if (stop_ && !thread_.joinable()) {
			return;
		}
		stop_ = true;
	}
	cv_.notify_one();
	if (thread_.joinable()) {
		thread_.join();
	}
}

void MapService::post_chunk(session::MapChunk &&c)
{
	{
		std::lock_guard<std::mutex> lk(mu_);
		queue_.emplace_back(std::move(c));
	}
	cv_.notify_one();
}

void MapService::post_lost(std::uint64_t session)
{
	{
		std::lock_guard<std::mutex> lk(mu_);
		queue_.emplace_back(Lost{session});
	}
	cv_.notify_one();
}

void MapService::post_end(std::uint64_t session)
{
	{
		std::lock_guard<std::mutex> lk(mu_);
		queue_.emplace_back(End{session});
	}
	cv_.notify_one();
}

void MapService::post_revoke(const std::string &device)
{
	{
		std::lock_guard<std::mutex> lk(mu_);
		queue_.emplace_back(Revoke{device});
	}
	cv_.notify_one();
}

void MapService::post_calibration(std::uint64_t session, const DeviceCalibration &c,
				  std::vector<session::TimedObservation> obs)
{
	{
		std::lock_guard<std::mutex> lk(mu_);
		queue_.emplace_back(Calibrate{session, c, std::move(obs)});
	}
	cv_.notify_one();
}

void MapService::calibrate(const Calibrate &e, std::uint64_t now)
{
	const bool rejected = map_.session_rejected(e.session);
	const double reach = cfg_.estimator.mag_calibration_match_ut;
	DeviceCalibration *same = nullptr, *least = nullptr;
	std::size_t mine = 0;
	double best = reach * reach;
	const std::string &device = e.c.device;
	for (auto &c : cals_) {
		if (c.device != device) {
			continue;
		}
		mine++;
		const double d2 = platform_bias_d2(c.platform_bias, e.c.platform_bias);
		if (d2 <= best) {
			best = d2;
			same = &c;
		}
		if (!least || c.observations < least->observations) {
			least = &c;
		}
	}
	if (rejected) {
		// The fit is the phone's own (the offset that makes its field agree with itself in
		// each cell it saw turned), whatever the map made of its directions, and a residual
		// can be what made the session disagree: one it ran uncorrected with, or one it
		// ran with a stale calibration for (a phone taken out of its magnetic case). So it
		// counts as any fit does; the session's rows stay out.
		log(Level::info,
		    "map: session s%llu was rejected: its device calibration fit is kept, its rows "
		    "are not",
		    static_cast<unsigned long long>(e.session));
	}
	// (before the fit changes cals_: the fits it must come after)
	const std::uint64_t since =
		fit_since(cals_, remote_, device, e.c.platform_bias, reach, now);
	auto stamp = [&](DeviceCalibration *c) {
		c->since_us = since;
		if (since > now) {
			log(Level::error,
			    "map: device %s: this gateway's clock (%llu us) is not past the "
			    "newest fit of that calibration state it knows (%llu us): the new "
			    "fit holds from %llu us, so that it is the newer (is the clock set?)",
			    device.c_str(), static_cast<unsigned long long>(now),
			    static_cast<unsigned long long>(since - 1),
			    static_cast<unsigned long long>(since));
		}
	};
	DeviceCalibration *to = same;
	const char *how = ", new";
	const double moved = same ? residual_distance(*same, e.c) : 0;
	if (to && moved > reach) {
		// The residual itself changed under the same platform state (a magnetic case put
		// on or taken off): an average with the old offset would fit neither, and every
		// session corrected by it would be off. The new fit replaces it.
		log(Level::info,
		    "map: device %s: its fit is %.1f uT from its calibration [%.2f, %.2f, %.2f] uT "
		    "(over estimator.mag_calibration_match_ut): the residual changed, the fit "
		    "replaces it",
		    device.c_str(), moved, to->hard_iron[0], to->hard_iron[1], to->hard_iron[2]);
		*to = e.c;
		stamp(to);
		how = ", replaced";
	} else if (to) {
		// the average of the fits of one calibration state, by observations
		const double n0 = std::min(to->observations, kCalibrationMemory),
			     n1 = e.c.observations, f = n1 / (n0 + n1);
		for (int k = 0; k < 3; k++) {
			to->hard_iron[k] += f * (e.c.hard_iron[k] - to->hard_iron[k]);
			to->platform_bias[k] += f * (e.c.platform_bias[k] - to->platform_bias[k]);
		}
		to->observations = n0 + n1;
		how = ", averaged";
		if (outranked(*to, remote_, reach)) {
			// Another gateway saw the residual change (a magnetic case put on) after this
			// fit's residual began; the phone here has it again (the case taken off), so it
			// holds again from now, or the map would keep taking theirs.
			log(Level::info,
			    "map: device %s: another gateway's newer calibration of that state has "
			    "another residual, and this fit agrees with ours: ours holds again",
			    device.c_str());
			stamp(to);
		}
	} else if (mine >= kMaxCalibrationsPerDevice) {
		*least = e.c;
		to = least;
		stamp(to);
	} else {
		cals_.push_back(e.c);
		to = &cals_.back();
		stamp(to);
	}
	log(Level::info,
	    "map: device %s calibration [%.2f, %.2f, %.2f] uT under platform bias "
	    "[%.1f, %.1f, %.1f] uT (%.0f observations%s)",
	    device.c_str(), to->hard_iron[0], to->hard_iron[1], to->hard_iron[2],
	    to->platform_bias[0], to->platform_bias[1], to->platform_bias[2], to->observations,
	    how);
	cals_changed_ = true;
	store_calibrations(device, now);
	if (e.obs.empty() || rejected) {
		return; // (a rejected session's rows were rolled back: none to recalibrate)
	}
	// What the session contributed went in with whatever it applied (its first session:
	// nothing); its observations, corrected with what the map keeps now, replace it.
	std::vector<session::TimedObservation> fixed(e.obs.size());
	for (std::size_t i = 0; i < fixed.size(); i++) {
		fixed[i] = {e.obs[i].t, remove_hard_iron(e.obs[i].o, to->hard_iron)};
	}
	const session::Recalibration r = map_.recalibrate_session(e.session, fixed, now);
	if (r.rows == 0) {
		return; // it contributed nothing that is still in the map
	}
	log(Level::info,
	    "map: session s%llu: %zu of the %zu rows of its contributions recalibrated from %zu "
	    "observations (direction changed %.2f deg on average)",
	    static_cast<unsigned long long>(e.session), r.rows, r.rows_held, r.observations,
	    r.mean_change_rad * 180.0 / fx::det::kPi);
	if (r.rejudged) {
		const double deg = 180.0 / fx::det::kPi;
		log(Level::info,
		    "map: session s%llu judged again with its recalibrated rows: bias against the "
		    "others %.1f -> %.1f deg, %.0f%% -> %.0f%% of its compared observations "
		    "disagree; %s",
		    static_cast<unsigned long long>(e.session), r.bias_before_rad * deg,
		    r.bias_after_rad * deg, 100 * r.disagree_before, 100 * r.disagree_after,
		    r.consistent_after == r.consistent_before
			    ? (r.consistent_after ? "consistent, as before"
						  : "not consistent, as before")
			    : (r.consistent_after ? "consistent now (it earns its device trust)"
						  : "no longer consistent (it earns no trust)"));
	}
}

session::CalibrationState MapService::own_calibrations(const std::string &device,
						       std::uint64_t now) const
{
	session::CalibrationState st;
	st.device = device;
	st.revision = now;
	for (const auto &c : cals_) {
		if (c.device == device) {
			st.slots.push_back(c);
		}
	}
	return st;
}

void MapService::store_calibrations(const std::string &device, std::uint64_t now)
{
	auto st = own_calibrations(device, now);
	if (st.slots.empty()) {
		emptied_.insert(device); // others must hear it, even after a broker outage
	} else {
		emptied_.erase(device);
	}
	if (on_calibrations_) {
		on_calibrations_(st);
		cal_published_[device] = st.revision;
	}
	writer_.post([device, v = std::move(st.slots), now](store::Store &s) {
		s.put_device_calibrations(device, v, now);
	});
}

void MapService::post_remote_calibrations(session::CalibrationState &&st)
{
	{
		std::lock_guard<std::mutex> lk(mu_);
		queue_.emplace_back(std::move(st));
	}
	cv_.notify_one();
}

void MapService::remote_calibrations(session::CalibrationState &st, std::uint64_t now)
{
	const auto key = std::make_pair(st.gateway, st.device);
	const auto it = remote_.find(key);
	if (it != remote_.end() && it->second.revision >= st.revision) {
		return; // the same state again (a reconnect), or an older one
	}
	if (it == remote_.end() && st.slots.empty()) {
		return;
	}
	log(Level::info, "map: gateway %s: device %s has %zu calibration%s", st.gateway.c_str(),
	    st.device.c_str(), st.slots.size(), st.slots.size() == 1 ? "" : "s");
	// Where the other gateway's residual and ours (of one calibration state) disagree, the
	// map takes the newer instead of averaging them (merge_calibrations): say which.
	const double reach = cfg_.estimator.mag_calibration_match_ut;
	for (const auto &c : st.slots) {
		for (const auto &o : cals_) {
			if (!same_state(o, c.device, c.platform_bias, reach)) {
				continue;
			}
			const double d = residual_distance(o, c);
			if (d > reach) {
				log(Level::info,
				    "map: device %s: gateway %s's calibration "
				    "[%.2f, %.2f, %.2f] uT is %.1f uT from ours "
				    "[%.2f, %.2f, %.2f] uT: the residual changed, "
				    "and the map takes %s (the newer)",
				    c.device.c_str(), st.gateway.c_str(), c.hard_iron[0],
				    c.hard_iron[1], c.hard_iron[2], d, o.hard_iron[0],
				    o.hard_iron[1], o.hard_iron[2],
				    c.since_us > o.since_us ? "theirs" : "ours");
			}
		}
	}
	writer_.post([g = st.gateway, d = st.device, r = st.revision, v = st.slots,
		      now](store::Store &s) { s.put_remote_calibrations(g, d, r, v, now); });
	// a device with none keeps its revision here, so an older state cannot bring them back
	remote_[key] = std::move(st);
	cals_changed_ = true;
}

void MapService::post_keep_snapshot(std::uint64_t version)
{
	{
		std::lock_guard<std::mutex> lk(mu_);
		queue_.emplace_back(Keep{version});
	}
	cv_.notify_one();
}

void MapService::post_remote(session::SegmentState &&st)
{
	{
		std::lock_guard<std::mutex> lk(mu_);
		queue_.emplace_back(std::move(st));
	}
	cv_.notify_one();
}

void MapService::post_republish(BrokerHolds held)
{
	{
		std::lock_guard<std::mutex> lk(mu_);
		queue_.emplace_back(Republish{std::move(held)});
	}
	cv_.notify_one();
}

std::shared_ptr<const MagMap> MapService::current(std::uint32_t &version) const
{
	std::lock_guard<std::mutex> lk(snap_mu_);
	version = snap_version_;
	return snap_;
}

MapService::Stats MapService::stats() const
{
	std::lock_guard<std::mutex> lk(snap_mu_);
	return stats_;
}

void MapService::handle(Event &e, std::uint64_t now)
{
	if (auto *c = std::get_if<session::MapChunk>(&e)) {
		const auto v = map_.add_chunk(*c, now);
		if (v == session::CrowdMap::session_inconsistent) {
			double bias = 0, n = 0;
			(void)map_.session_bias(c->session, bias, n);
			log(Level::info,
			    "map: session s%llu of %s is inconsistent with the map: rolled back, "
			    "device weight now %.3f",
			    static_cast<unsigned long long>(c->session), c->device.c_str(),
			    map_.device_weight(c->device));
		}
		if (cfg_.log_map_chunks && v == session::CrowdMap::chunk_applied) {
			log(Level::info, "map: chunk applied session=%llu seq=%u",
			    static_cast<unsigned long long>(c->session), c->seq);
		}
	} else if (auto *l = std::get_if<Lost>(&e)) {
		map_.session_lost(l->session, now);
	} else if (auto *en = std::get_if<End>(&e)) {
		map_.session_end(en->session, now);
	} else if (auto *r = std::get_if<Revoke>(&e)) {
		map_.revoke_device(r->device, now);
		log(Level::info, "map: contributions of revoked device %s rolled back",
		    r->device.c_str());
		// the token's device and its sub-devices ("ID:N") lose their calibrations
		std::set<std::string> gone;
		std::erase_if(cals_, [&](const DeviceCalibration &c) {
			const bool of = store::is_device_or_sub(r->device, c.device);
			if (of) {
				gone.insert(c.device);
			}
			return of;
		});
		for (const auto &d : gone) {
			store_calibrations(d, now);
		}
		// and what other gateways said of them is not used here any more
		for (auto &[key, rs] : remote_) {
			if (!rs.slots.empty() && store::is_device_or_sub(r->device, key.second)) {
				rs.slots.clear();
				gone.insert(key.second);
				writer_.post([g = key.first, d = key.second, rev = rs.revision,
					      now](store::Store &s) {
					s.put_remote_calibrations(g, d, rev, {}, now);
				});
			}
		}
		cals_changed_ = cals_changed_ || !gone.empty();
	} else if (auto *cal = std::get_if<Calibrate>(&e)) {
		calibrate(*cal, now);
	} else if (auto *rc = std::get_if<session::CalibrationState>(&e)) {
		remote_calibrations(*rc, now);
	} else if (auto *st = std::get_if<session::SegmentState>(&e)) {
		// the decay the origin would have applied since it took this state
		const double factor =
			session::segment_decay(st->revision, now, cfg_.map_half_life_days);
		const auto v = map_.put_remote(*st, factor, now);
		if (v == session::CrowdMap::remote_rejected) {
			log(Level::error, "map: segment %llu from gateway %s rejected (malformed)",
			    static_cast<unsigned long long>(st->segment), st->gateway.c_str());
		} else if (cfg_.log_map_chunks && v == session::CrowdMap::remote_applied) {
			log(Level::info,
			    "map: remote segment applied gateway=%s segment=%llu state=%d",
			    st->gateway.c_str(), static_cast<unsigned long long>(st->segment),
			    st->state);
		}
	} else if (auto *rp = std::get_if<Republish>(&e)) {
		republish_ = true; // the segments: at the next publish
		held_ = std::move(rp->held);
		if (on_calibrations_) {
			std::set<std::string> devs = emptied_; // none now: say so again
			for (const auto &c : cals_) {
				devs.insert(c.device);
			}
			for (const auto &d : devs) {
				const auto pub = cal_published_.find(d);
				const auto h = held_.calibrations.find(d);
				if (pub != cal_published_.end() && h != held_.calibrations.end() &&
				    h->second == pub->second) {
					broker_held_++;
					continue;
				}
				const auto st = own_calibrations(d, now);
				on_calibrations_(st);
				cal_published_[d] = st.revision;
				republished_++;
			}
			sync_counts();
		}
	} else if (auto *k = std::get_if<Keep>(&e)) {
		std::shared_ptr<const MagMap> m;
		{
			std::lock_guard<std::mutex> lk(snap_mu_);
			if (snap_version_ == k->version) {
				m = snap_;
			}
		}
		const std::uint64_t ver = k->version;
		if (m) {
			writer_.post([m, ver](store::Store &s) { s.put_map_snapshot(ver, *m); });
		}
	}
}

void MapService::sync_counts()
{
	std::lock_guard<std::mutex> lk(snap_mu_);
	stats_.republished = republished_;
	stats_.broker_held = broker_held_;
	stats_.retracted = retracted_n_;
}

std::vector<std::uint64_t> MapService::expired_tombstones(std::uint64_t now) const
{
	const auto ttl = static_cast<std::uint64_t>(cfg_.map_tombstone_days * 86400e6);
	return now > ttl ? map_.own_tombstones_before(now - ttl) : std::vector<std::uint64_t>{};
}

void MapService::retract_expired(std::uint64_t now)
{
	if (!on_retract_) {
		return;
	}
	std::size_t k = 0;
	for (std::uint64_t id : expired_tombstones(now)) {
		if (retracted_.insert(id).second) {
			on_retract_(id);
			retracted_n_++;
			k++;
		}
	}
	if (k > 0) {
		log(Level::info,
		    "map: %zu rolled-back segment%s past map.tombstone_days taken off the broker",
		    k, k == 1 ? "" : "s");
		sync_counts();
	}
}

void MapService::commit_delta(std::uint64_t now, bool publish)
{
	const bool changed = map_.changes() != published_changes_ || cals_changed_;
	if (publish && changed) {
		version_++;
		published_changes_ = map_.changes();
		cals_changed_ = false;
	}
	auto d = map_.take_delta();
	for (const auto &g : d.segments) {
		if (g.origin.empty()) {
			to_publish_.insert(g.id);
		}
	}
	if (publish && on_contribution_) {
		session::SegmentState st;
		if (republish_) {
			// what changed since the last publish goes out below anyway
			const auto expired = expired_tombstones(now);
			for (std::uint64_t id : map_.own_segments()) {
				if (to_publish_.count(id) != 0) {
					continue;
				}
				const auto h = held_.segments.find(id);
				if (std::binary_search(expired.begin(), expired.end(), id)) {
					// an old tombstone is not published again; one the broker still
					// holds (its retraction was lost in an outage) is retracted again
					retracted_.insert(id);
					if (h != held_.segments.end() && on_retract_) {
						on_retract_(id);
						retracted_n_++;
					}
					continue;
				}
				if (!map_.export_segment(id, st)) {
					continue;
				}
				if (h != held_.segments.end() && h->second == st.revision) {
					broker_held_++;
					continue;
				}
				on_contribution_(st);
				republished_++;
			}
			republish_ = false;
			held_ = {};
			sync_counts();
		}
		for (std::uint64_t id : to_publish_) {
			if (map_.export_segment(id, st)) {
				on_contribution_(st);
			}
		}
		to_publish_.clear();
	}
	if (d.empty() && !(publish && changed)) {
		return;
	}
	const std::uint64_t v = publish && changed ? version_ : 0;
	const std::size_t cells = map_.cells();
	const double tw = map_.total_weight();
	writer_.post([d = std::move(d), v, cells, tw, now](store::Store &s) {
		s.apply_map_delta(d, v, cells, tw, now);
	});
	if (publish && changed) {
		auto m = snapshot();
		m->set_version(v);
		if (cfg_.store_record) {
			const std::size_t keep = cfg_.map_snapshots_keep;
			writer_.post([m, v, keep](store::Store &s) {
				s.put_map_snapshot(v, *m);
				s.prune_map_snapshots(keep);
			});
		}
		{
			std::lock_guard<std::mutex> lk(snap_mu_);
			snap_ = m->cells() > 0 ? std::shared_ptr<const MagMap>(m) : nullptr;
			snap_version_ = static_cast<std::uint32_t>(v);
			stats_ = {v,
				  cells,
				  tw,
				  map_.counters(),
				  m->calibrations().size(),
				  republished_,
				  broker_held_,
				  retracted_n_};
		}
		if (on_version_) {
			on_version_(v, cells, tw);
		}
	} else {
		std::lock_guard<std::mutex> lk(snap_mu_);
		stats_.counters = map_.counters();
	}
}

void MapService::run()
{
	using clock = std::chrono::steady_clock;
	auto next_publish = clock::now();
	auto next_decay =
		clock::now() + std::chrono::duration_cast<clock::duration>(
				       std::chrono::duration<double>(cfg_.map_decay_every_s));
	const double factor =
		std::pow(0.5, cfg_.map_decay_every_s / (cfg_.map_half_life_days * 86400.0));
	std::deque<Event> batch;
	for (;;) {
		{
			std::unique_lock<std::mutex> lk(mu_);
			cv_.wait_for(lk, std::chrono::milliseconds(100),
				     [&] { return stop_ || !queue_.empty(); });
			batch.swap(queue_);
			if (stop_ && batch.empty()) {
				break;
			}
		}
		const std::uint64_t now = store::now_us();
		for (auto &e : batch) {
			handle(e, now);
		}
		batch.clear();
		const auto t = clock::now();
		if (t >= next_decay) {
			map_.decay(factor);
			retract_expired(now);
			next_decay =
				t + std::chrono::duration_cast<clock::duration>(
					    std::chrono::duration<double>(cfg_.map_decay_every_s));
		}
		const bool publish = t >= next_publish;
		if (publish) {
			next_publish =
				t + std::chrono::duration_cast<clock::duration>(
					    std::chrono::duration<double>(cfg_.map_publish_s));
		}
		commit_delta(now, publish);
	}
	commit_delta(store::now_us(), true);
}

} // namespace lodestone::service
