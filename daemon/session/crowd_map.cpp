// SPDX-License-Identifier: BSD-3-Clause
#include "session/crowd_map.hpp"

#include <algorithm>
#include <cmath>

#include "core/fixed.hpp"

namespace lodestone::session
{
namespace det = fx::det;

namespace
{

constexpr double kDeg = det::kPi / 180.0;
// Stand-in session ids of other gateways' sessions start here (local ones count from 1).
constexpr std::uint64_t kRemoteSession = std::uint64_t{1} << 62;

using det::wrap_pi;

int yaw_sector(double yaw)
{
	double u = yaw / (2 * det::kPi);
	u -= std::floor(u);
	const int s = static_cast<int>(u * 8.0);
	return s < 0 ? 0 : (s > 7 ? 7 : s);
}

// Circular mean and standard deviation of a cell (as MagMap::cell_direction).
bool direction(const CellSums &c, double &mean, double &sigma)
{
	if (!(c.n > 0)) {
		return false;
	}
	const double R = det::sqrt(c.c * c.c + c.s * c.s) / c.n;
	mean = det::atan2(c.s, c.c);
	sigma = R >= 1 ? 0 : (R > 1e-12 ? det::sqrt(-2 * det::log(R)) : 3.0);
	return true;
}

} // namespace

void CellSums::add(const CellSums &o, double f) noexcept
{
	n += f * o.n;
	c += f * o.c;
	s += f * o.s;
	mag += f * o.mag;
	mag2 += f * o.mag2;
	inc += f * o.inc;
	inc2 += f * o.inc2;
	for (int k = 0; k < 8; k++) {
		sector[k] += f * o.sector[k];
	}
}

void CellSums::scale(double f) noexcept
{
	n *= f;
	c *= f;
	s *= f;
	mag *= f;
	mag2 *= f;
	inc *= f;
	inc2 *= f;
	for (double &v : sector) {
		v *= f;
	}
}

std::uint8_t CellSums::sector_bits() const noexcept
{
	unsigned b = 0;
	for (int k = 0; k < 8; k++) {
		if (sector[k] > 1e-3) {
			b |= 1u << k;
		}
	}
	return static_cast<std::uint8_t>(b);
}

double segment_decay(std::uint64_t revision_us, std::uint64_t now_us, double half_life_days)
{
	const double age_s =
		now_us > revision_us ? static_cast<double>(now_us - revision_us) * 1e-6 : 0.0;
	return std::pow(0.5, age_s / (half_life_days * 86400.0));
}

CellKey cell_key(std::int32_t ix, std::int32_t iy) noexcept
{
	return static_cast<CellKey>(
		(static_cast<std::uint64_t>(static_cast<std::uint32_t>(ix)) << 32) |
		static_cast<std::uint32_t>(iy));
}

bool cell_of(double x, double y, double cell_m, CellKey &k) noexcept
{
	if (!std::isfinite(x) || !std::isfinite(y) || std::fabs(x) > 1e6 || std::fabs(y) > 1e6) {
		return false;
	}
	k = cell_key(static_cast<std::int32_t>(std::floor(x / cell_m)),
		     static_cast<std::int32_t>(std::floor(y / cell_m)));
	return true;
}

std::int32_t key_ix(CellKey k) noexcept
{
	return static_cast<std::int32_t>(
		static_cast<std::uint32_t>(static_cast<std::uint64_t>(k) >> 32));
}

std::int32_t key_iy(CellKey k) noexcept
{
	return static_cast<std::int32_t>(
		static_cast<std::uint32_t>(static_cast<std::uint64_t>(k) & 0xFFFFFFFFu));
}

// ---- ChunkBuilder ------------------------------------------------------------------------

void ChunkBuilder::add(const MagObservation &o, double t)
{
	CellKey k = 0;
	if (!cell_of(o.x, o.y, cell_m_, k)) {
		return;
	}
	if (cells_.empty()) {
		t_start_ = t;
	}
	CellSums *c = nullptr;
	for (auto &e : cells_) {
		if (e.first == k) {
			c = &e.second;
		}
	}
	if (!c) {
		cells_.emplace_back(k, CellSums{});
		c = &cells_.back().second;
	}
	// each observation by its own weight (MagObservation::weight, as MagMap::add counts it;
	// the estimator's are 1); the device's trust multiplies the whole chunk later
	// (CrowdMap::add_chunk)
	const double w = o.weight;
	double sn = 0, cs = 0;
	det::sincos(o.dir_rad, sn, cs);
	c->n += w;
	c->c += w * cs;
	c->s += w * sn;
	c->mag += w * o.magnitude_ut;
	c->mag2 += w * o.magnitude_ut * o.magnitude_ut;
	c->inc += w * o.inclination_rad;
	c->inc2 += w * o.inclination_rad * o.inclination_rad;
	c->sector[yaw_sector(o.device_yaw_rad)] += w;
	samples_++;
}

std::vector<std::pair<CellKey, CellSums>> ChunkBuilder::take()
{
	samples_ = 0;
	return std::exchange(cells_, {});
}

// ---- CrowdMap ----------------------------------------------------------------------------

CrowdMap::CrowdMap(const CrowdMapParams &p) : p_(p), next_remote_session_(kRemoteSession)
{
}

void CrowdMap::touch(std::uint64_t seg, Segment &g, std::uint64_t now_us)
{
	// the revision other gateways order this segment's states by: strictly increasing
	g.updated_us = std::max(now_us, g.updated_us + 1);
	dirty_segs_.insert(seg);
}

double CrowdMap::weight_of(const std::string &device, double hint)
{
	auto it = weights_.find(device);
	if (it != weights_.end()) {
		return it->second;
	}
	const double w = hint >= 0 ? hint : p_.new_device_weight;
	weights_[device] = w;
	dirty_devs_.insert(device);
	return w;
}

void CrowdMap::set_weight(const std::string &device, double w)
{
	w = std::clamp(w, p_.min_device_weight, p_.max_device_weight);
	weights_[device] = w;
	dirty_devs_.insert(device);
}

double CrowdMap::device_weight(const std::string &device) const
{
	auto it = weights_.find(device);
	return it == weights_.end() ? p_.new_device_weight : it->second;
}

CellSums CrowdMap::session_sum(CellKey k, std::uint64_t session) const
{
	CellSums s;
	auto it = entries_.find(k);
	if (it == entries_.end()) {
		return s;
	}
	for (const Entry &e : it->second) {
		auto sg = segs_.find(e.segment);
		if (sg != segs_.end() && sg->second.session == session) {
			s.add(e.sums);
		}
	}
	return s;
}

std::uint32_t CrowdMap::cell_sessions(CellKey k) const
{
	auto it = entries_.find(k);
	if (it == entries_.end()) {
		return 0;
	}
	std::vector<std::uint64_t> seen;
	for (const Entry &e : it->second) {
		auto sg = segs_.find(e.segment);
		const std::uint64_t s = sg == segs_.end() ? 0 : sg->second.session;
		if (std::find(seen.begin(), seen.end(), s) == seen.end()) {
			seen.push_back(s);
		}
	}
	return static_cast<std::uint32_t>(seen.size());
}

void CrowdMap::recompute_cell(CellKey k)
{
	auto it = entries_.find(k);
	dirty_cells_.insert(k);
	if (it == entries_.end() || it->second.empty()) {
		if (it != entries_.end()) {
			entries_.erase(it);
		}
		cells_.erase(k);
		return;
	}
	CellSums s;
	for (const Entry &e : it->second) {
		s.add(e.sums);
	}
	cells_[k] = s;
}

CrowdMap::ChunkVerdict CrowdMap::add_chunk(const MapChunk &ch, std::uint64_t now_us)
{
	Session &ss = sessions_[ch.session];
	if (ss.device.empty()) {
		ss.device = ch.device;
	}
	if (ss.bad || ch.cells.empty()) {
		c_.chunks_ignored++;
		return chunk_ignored;
	}
	c_.chunks++;
	const double w = weight_of(ch.device, ch.device_weight);

	if (ch.cells.size() > p_.segment_max_cells) {
		c_.chunks_ignored++; // more cells than a segment holds: not a walking phone's
		return chunk_ignored;
	}

	// The session's open segment, or a new one every segment_s of session time or when
	// this chunk's new cells would not fit.
	Segment *seg = nullptr;
	std::uint64_t seg_id = 0;
	if (!ss.segments.empty()) {
		auto it = segs_.find(ss.segments.back());
		std::size_t fresh = 0;
		if (it != segs_.end()) {
			const auto &keys = it->second.keys;
			for (const auto &kc : ch.cells) {
				fresh +=
					std::find(keys.begin(), keys.end(), kc.first) == keys.end();
			}
		}
		if (it != segs_.end() && it->second.state == 0 &&
		    ch.t_start - it->second.t_start < p_.segment_s &&
		    it->second.keys.size() + fresh <= p_.segment_max_cells) {
			seg = &it->second;
			seg_id = it->first;
		} else if (it != segs_.end() && it->second.state == 0) {
			it->second.state = 1;
			touch(it->first, it->second, now_us);
		}
	}
	if (!seg) {
		seg_id = next_segment_++;
		Segment s{ch.session, ch.device, 0,  0, ch.t_start, w, now_us,
			  now_us,     {},        {}, 0, 0,          0};
		seg = &segs_.emplace(seg_id, std::move(s)).first->second;
		ss.segments.push_back(seg_id);
	}

	// Compare with what others put in the same cells (before this chunk goes in).
	const double max_sigma = p_.compare_max_sigma_deg * kDeg;
	const double change = p_.change_deg * kDeg;
	std::vector<std::pair<CellKey, double>> heal; // cells with entries that disagree
	for (const auto &[k, sums] : ch.cells) {
		auto ci = cells_.find(k);
		double mm = 0, ms = 0;
		if (ci == cells_.end() || !direction(sums, mm, ms)) {
			continue;
		}
		CellSums others = ci->second;
		others.add(session_sum(k, ch.session), -1.0);
		// entries of other sessions that disagree with this chunk (candidates for healing)
		for (const Entry &e : entries_.at(k)) {
			auto sg = segs_.find(e.segment);
			double em = 0, es = 0;
			if (sg != segs_.end() && sg->second.session != ch.session &&
			    direction(e.sums, em, es) && std::fabs(wrap_pi(mm - em)) > change) {
				heal.emplace_back(k, mm);
				break;
			}
		}
		double om = 0, os = 0;
		// a reference: compare_min_n observations' worth of weight, a clear direction
		if (others.n < p_.compare_min_n * p_.new_device_weight ||
		    !direction(others, om, os) || os > max_sigma) {
			continue;
		}
		const double res = wrap_pi(mm - om);
		ss.compared.insert(k);
		if (std::fabs(res) > change) {
			ss.Nd += sums.n;
			continue;
		}
		double sn = 0, cs = 0;
		det::sincos(res, sn, cs);
		ss.C += sums.n * cs;
		ss.S += sums.n * sn;
		ss.N += sums.n;
	}
	const double total = ss.N + ss.Nd;
	if (total >= p_.min_compare &&
	    static_cast<int>(ss.compared.size()) >= p_.min_compare_cells) {
		const double bias = ss.N > 0 ? det::atan2(ss.S, ss.C) : 0.0;
		const double disagree = ss.Nd / total;
		if (disagree > 0.5 || std::fabs(bias) > p_.inconsistent_deg * kDeg) {
			ss.bad = true;
			c_.sessions_inconsistent++;
			for (std::uint64_t sg : ss.segments) {
				rollback_segment(sg, now_us);
			}
			set_weight(ss.device, weight_of(ss.device, -1) * p_.penalty);
			changes_++;
			return session_inconsistent;
		}
		if (std::fabs(bias) < p_.consistent_deg * kDeg && disagree < 0.3) {
			// A consistent session that disagrees with what others put in a cell: the
			// room changed there. The disagreeing entries age faster.
			for (const auto &[k, mm] : heal) {
				auto it = entries_.find(k);
				if (it == entries_.end()) {
					continue;
				}
				for (Entry &e : it->second) {
					auto sg = segs_.find(e.segment);
					double em = 0, es = 0;
					// only this gateway's own rows: they travel to the others
					if (sg != segs_.end() && sg->second.session != ch.session &&
					    sg->second.origin.empty() &&
					    direction(e.sums, em, es) &&
					    std::fabs(wrap_pi(mm - em)) > change) {
						e.sums.scale(p_.change_decay);
						dirty_rows_.insert({e.segment, k});
						touch(sg->first, sg->second, now_us);
					}
				}
				recompute_cell(k);
				c_.cells_healed++;
			}
		}
	}

	// Apply, weighted and capped per session and cell.
	for (const auto &[k, sums] : ch.cells) {
		const double mine = session_sum(k, ch.session).n;
		const double want = w * sums.n;
		double f = w;
		if (mine + want > p_.session_cell_cap) {
			const double room = std::max(0.0, p_.session_cell_cap - mine);
			f = sums.n > 0 ? room / sums.n : 0;
			c_.capped++;
		}
		if (!(f > 0)) {
			continue;
		}
		auto &vec = entries_[k];
		Entry *e = nullptr;
		for (Entry &x : vec) {
			if (x.segment == seg_id) {
				e = &x;
			}
		}
		if (!e) {
			vec.push_back({seg_id, CellSums{}});
			e = &vec.back();
			seg->keys.push_back(k);
		}
		e->sums.add(sums, f);
		cells_[k].add(sums, f);
		dirty_rows_.insert({seg_id, k});
		dirty_cells_.insert(k);
		c_.observations += static_cast<std::uint64_t>(sums.n);
	}
	seg->last_chunk = ch.seq;
	touch(seg_id, *seg, now_us);
	changes_++;
	return chunk_applied;
}

void CrowdMap::rollback_segment(std::uint64_t seg, std::uint64_t now_us)
{
	auto it = segs_.find(seg);
	if (it == segs_.end() || it->second.state == 2) {
		return;
	}
	for (CellKey k : it->second.keys) {
		auto e = entries_.find(k);
		if (e != entries_.end()) {
			auto &v = e->second;
			v.erase(std::remove_if(v.begin(), v.end(),
					       [&](const Entry &x) { return x.segment == seg; }),
				v.end());
		}
		dirty_rows_.insert({seg, k});
		recompute_cell(k);
	}
	it->second.keys.clear();
	it->second.state = 2;
	touch(seg, it->second, now_us);
	c_.segments_rolled_back++;
	changes_++;
}

Recalibration CrowdMap::recalibrate_session(std::uint64_t session,
					    const std::vector<TimedObservation> &obs,
					    std::uint64_t now_us)
{
	Recalibration out;
	const auto ss = sessions_.find(session);
	if (ss == sessions_.end() || ss->second.bad || ss->second.segments.empty()) {
		return out;
	}
	// The session's segments in the order they were opened, which is the order of their
	// start times: an observation belongs to the last one that started at or before it.
	const std::vector<std::uint64_t> &ids = ss->second.segments;
	std::vector<double> starts;
	starts.reserve(ids.size());
	for (std::uint64_t id : ids) {
		const auto g = segs_.find(id);
		starts.push_back(g == segs_.end() ? -1e300 : g->second.t_start);
	}
	struct Acc {
		double n = 0, c = 0, s = 0, mag = 0, mag2 = 0, inc = 0, inc2 = 0;
	};
	std::map<std::pair<std::uint64_t, CellKey>, Acc> acc;
	for (const TimedObservation &to : obs) {
		const MagObservation &o = to.o;
		CellKey k = 0;
		if (!cell_of(o.x, o.y, p_.cell_m, k) || !std::isfinite(o.dir_rad) ||
		    !std::isfinite(o.magnitude_ut) || !std::isfinite(o.inclination_rad)) {
			continue;
		}
		const auto at = std::upper_bound(starts.begin(), starts.end(), to.t);
		if (at == starts.begin()) {
			continue;
		}
		const std::uint64_t id = ids[static_cast<std::size_t>(at - starts.begin()) - 1];
		Acc &a = acc[{id, k}];
		double sn = 0, cs = 0;
		det::sincos(o.dir_rad, sn, cs);
		a.n += 1;
		a.c += cs;
		a.s += sn;
		a.mag += o.magnitude_ut;
		a.mag2 += o.magnitude_ut * o.magnitude_ut;
		a.inc += o.inclination_rad;
		a.inc2 += o.inclination_rad * o.inclination_rad;
	}
	double wsum = 0, change = 0;
	std::set<std::uint64_t> touched;
	for (const auto &[where, a] : acc) {
		const auto &[id, k] = where;
		const auto g = segs_.find(id);
		const auto e = entries_.find(k);
		if (g == segs_.end() || g->second.state == 2 || !g->second.origin.empty() ||
		    e == entries_.end()) {
			continue;
		}
		for (Entry &x : e->second) {
			if (x.segment != id || !(x.sums.n > 0)) {
				continue;
			}
			CellSums &r = x.sums;
			const double f = r.n / a.n;
			const double before = det::atan2(r.s, r.c), after = det::atan2(a.s, a.c);
			change += r.n * std::fabs(wrap_pi(after - before));
			wsum += r.n;
			r.c = f * a.c;
			r.s = f * a.s;
			r.mag = f * a.mag;
			r.mag2 = f * a.mag2;
			r.inc = f * a.inc;
			r.inc2 = f * a.inc2;
			dirty_rows_.insert({id, k});
			recompute_cell(k);
			touched.insert(id);
			out.rows++;
			out.observations += static_cast<std::size_t>(a.n);
		}
	}
	for (std::uint64_t id : touched) {
		touch(id, segs_.at(id), now_us);
	}
	for (std::uint64_t id : ids) {
		const auto g = segs_.find(id);
		if (g == segs_.end() || g->second.state == 2 || !g->second.origin.empty()) {
			continue;
		}
		for (const CellKey k : g->second.keys) {
			const auto e = entries_.find(k);
			if (e == entries_.end()) {
				continue;
			}
			for (const Entry &x : e->second) {
				out.rows_held += x.segment == id && x.sums.n > 0 ? 1 : 0;
			}
		}
	}
	if (out.rows > 0) {
		out.mean_change_rad = change / wsum;
		c_.rows_recalibrated += out.rows;
		changes_++;
		(void)rejudge(session, ss->second, out);
	}
	return out;
}

void CrowdMap::session_lost(std::uint64_t session, std::uint64_t now_us)
{
	auto it = sessions_.find(session);
	if (it == sessions_.end()) {
		return;
	}
	auto &segs = it->second.segments;
	int n = 0;
	for (auto s = segs.rbegin(); s != segs.rend() && n < p_.lost_rollback_segments; ++s, ++n) {
		rollback_segment(*s, now_us);
	}
	c_.lost_rollbacks++;
}

bool CrowdMap::session_rejected(std::uint64_t session) const
{
	const auto it = sessions_.find(session);
	return it != sessions_.end() && it->second.bad;
}

void CrowdMap::session_end(std::uint64_t session, std::uint64_t now_us)
{
	auto it = sessions_.find(session);
	if (it == sessions_.end()) {
		return;
	}
	Session &ss = it->second;
	for (std::uint64_t s : ss.segments) {
		auto sg = segs_.find(s);
		if (sg != segs_.end() && sg->second.state == 0) {
			sg->second.state = 1;
			touch(s, sg->second, now_us);
		}
	}
	if (consistent(ss)) {
		c_.sessions_consistent++;
		set_weight(ss.device, weight_of(ss.device, -1) + p_.reward);
	}
	sessions_.erase(it);
}

bool CrowdMap::consistent(const Session &ss) const
{
	const double total = ss.N + ss.Nd;
	return !ss.bad && total >= p_.min_compare &&
	       static_cast<int>(ss.compared.size()) >= p_.min_compare_cells && ss.N > 0 &&
	       ss.Nd / total < 0.3 && std::fabs(det::atan2(ss.S, ss.C)) < p_.consistent_deg * kDeg;
}

bool CrowdMap::rejudge(std::uint64_t session, Session &ss, Recalibration &out) const
{
	// The comparison add_chunk() makes, per cell the session was compared in, with the
	// session's rows as they are now against everyone else's; a row counts its observations
	// (its weight over its segment's).
	const double max_sigma = p_.compare_max_sigma_deg * kDeg;
	const double change = p_.change_deg * kDeg;
	double C = 0, S = 0, N = 0, Nd = 0;
	for (const CellKey k : ss.compared) {
		const auto ci = cells_.find(k);
		const auto e = entries_.find(k);
		if (ci == cells_.end() || e == entries_.end()) {
			continue;
		}
		CellSums mine;
		double count = 0;
		for (const Entry &x : e->second) {
			const auto g = segs_.find(x.segment);
			if (g != segs_.end() && g->second.session == session &&
			    g->second.origin.empty() && g->second.weight > 0) {
				mine.add(x.sums);
				count += x.sums.n / g->second.weight;
			}
		}
		CellSums others = ci->second;
		others.add(mine, -1.0);
		double mm = 0, ms = 0, om = 0, os = 0;
		if (!(count > 0) || !direction(mine, mm, ms) ||
		    others.n < p_.compare_min_n * p_.new_device_weight ||
		    !direction(others, om, os) || os > max_sigma) {
			continue;
		}
		const double res = wrap_pi(mm - om);
		if (std::fabs(res) > change) {
			Nd += count;
			continue;
		}
		double sn = 0, cs = 0;
		det::sincos(res, sn, cs);
		C += count * cs;
		S += count * sn;
		N += count;
	}
	if (!(N + Nd > 0)) {
		return false;
	}
	const auto bias = [](const Session &x) { return x.N > 0 ? det::atan2(x.S, x.C) : 0.0; };
	out.rejudged = true;
	out.bias_before_rad = bias(ss);
	out.disagree_before = ss.N + ss.Nd > 0 ? ss.Nd / (ss.N + ss.Nd) : 0;
	out.consistent_before = consistent(ss);
	ss.C = C;
	ss.S = S;
	ss.N = N;
	ss.Nd = Nd;
	out.bias_after_rad = bias(ss);
	out.disagree_after = Nd / (N + Nd);
	out.consistent_after = consistent(ss);
	return true;
}

void CrowdMap::revoke_device(const std::string &device, std::uint64_t now_us)
{
	std::vector<std::uint64_t> ids;
	for (const auto &[id, s] : segs_) {
		if (s.device == device && s.state != 2 && s.origin.empty()) {
			ids.push_back(id);
		}
	}
	std::sort(ids.begin(), ids.end());
	for (std::uint64_t id : ids) {
		rollback_segment(id, now_us);
	}
	for (auto &[id, s] : sessions_) {
		if (s.device == device) {
			s.bad = true;
		}
	}
	c_.devices_revoked++;
	changes_++;
}

void CrowdMap::decay(double factor)
{
	if (!(factor > 0) || factor >= 1) {
		return;
	}
	for (auto it = entries_.begin(); it != entries_.end();) {
		auto &v = it->second;
		dirty_cells_.insert(it->first); // cells are rewritten; rows decay in the store
		for (Entry &e : v) {
			e.sums.scale(factor);
		}
		v.erase(std::remove_if(v.begin(), v.end(),
				       [&](const Entry &x) {
					       if (x.sums.n < p_.prune_n) {
						       auto sg = segs_.find(x.segment);
						       if (sg != segs_.end()) {
							       auto &keys = sg->second.keys;
							       keys.erase(std::remove(keys.begin(),
										      keys.end(),
										      it->first),
									  keys.end());
						       }
						       return true;
					       }
					       return false;
				       }),
			v.end());
		const CellKey k = it->first;
		if (v.empty()) {
			it = entries_.erase(it);
			cells_.erase(k);
		} else {
			CellSums s;
			for (const Entry &e : v) {
				s.add(e.sums);
			}
			cells_[k] = s;
			++it;
		}
	}
	pending_decay_ *= factor;
	c_.decays++;
	changes_++;
}

double CrowdMap::total_weight() const noexcept
{
	double t = 0;
	for (const auto &[k, c] : cells_) {
		t += c.n;
	}
	return t;
}

MagMap CrowdMap::snapshot() const
{
	MagMap::Params mp;
	mp.cell_m = p_.cell_m;
	mp.levels = p_.levels;
	MagMap m(mp);
	std::vector<CellKey> keys;
	keys.reserve(cells_.size());
	for (const auto &[k, c] : cells_) {
		keys.push_back(k);
	}
	std::sort(keys.begin(), keys.end()); // deterministic order of the coarse sums
	for (CellKey k : keys) {
		const CellSums &s = cells_.at(k);
		if (!(s.n > 1e-9)) {
			continue;
		}
		MagCell c;
		c.n = s.n;
		c.c = s.c;
		c.s = s.s;
		c.mag = s.mag;
		c.mag2 = s.mag2;
		c.inc = s.inc;
		c.inc2 = s.inc2;
		c.sectors = s.sector_bits();
		c.sessions = cell_sessions(k);
		m.put(key_ix(k), key_iy(k), c);
	}
	return m;
}

bool CrowdMap::session_bias(std::uint64_t session, double &bias_rad, double &n) const
{
	auto it = sessions_.find(session);
	if (it == sessions_.end() || !(it->second.N + it->second.Nd > 0)) {
		return false;
	}
	bias_rad = it->second.N > 0 ? det::atan2(it->second.S, it->second.C) : 0.0;
	n = it->second.N + it->second.Nd;
	return true;
}

MapDelta CrowdMap::take_delta()
{
	MapDelta d;
	d.decay = pending_decay_;
	d.prune_n = p_.prune_n;
	pending_decay_ = 1.0;
	for (const auto &[seg, k] : dirty_rows_) {
		MapDelta::Row r{seg, k, true, CellSums{}};
		auto e = entries_.find(k);
		if (e != entries_.end()) {
			for (const Entry &x : e->second) {
				if (x.segment == seg) {
					r.erase = false;
					r.sums = x.sums;
				}
			}
		}
		d.rows.push_back(r);
	}
	for (CellKey k : dirty_cells_) {
		auto c = cells_.find(k);
		if (c == cells_.end()) {
			d.cells.push_back({k, true, CellSums{}, 0});
		} else {
			d.cells.push_back({k, false, c->second, cell_sessions(k)});
		}
	}
	for (std::uint64_t id : dirty_segs_) {
		auto s = segs_.find(id);
		if (s != segs_.end()) {
			const Segment &g = s->second;
			d.segments.push_back({id, g.session, g.device, g.state, g.last_chunk,
					      g.weight, g.created_us, g.updated_us, g.origin,
					      g.origin_segment, g.origin_session, g.revision});
		}
	}
	for (const std::string &dev : dirty_devs_) {
		d.devices.push_back({dev, device_weight(dev)});
	}
	dirty_rows_.clear();
	dirty_cells_.clear();
	dirty_segs_.clear();
	dirty_devs_.clear();
	return d;
}

void CrowdMap::load_segment(std::uint64_t id, std::uint64_t session, const std::string &device,
			    int state, std::uint32_t last_chunk, std::uint64_t created_us,
			    std::uint64_t updated_us)
{
	Segment s{session,
		  device,
		  state == 0 ? 1 : state,
		  last_chunk,
		  0,
		  0,
		  created_us,
		  std::max(created_us, updated_us),
		  {},
		  {},
		  0,
		  0,
		  0};
	segs_[id] = std::move(s);
	next_segment_ = std::max(next_segment_, id + 1);
	if (state == 0) {
		auto &g = segs_.at(id);
		touch(id, g, g.updated_us); // closed now: its session died with the last daemon
	}
}

void CrowdMap::load_remote(std::uint64_t id, const std::string &origin,
			   std::uint64_t origin_segment, std::uint64_t origin_session,
			   std::uint64_t revision, int state)
{
	auto it = segs_.find(id);
	if (it == segs_.end() || origin.empty()) {
		return;
	}
	Segment &g = it->second;
	g.origin = origin;
	g.origin_segment = origin_segment;
	g.origin_session = origin_session;
	g.revision = revision;
	g.state = state; // the origin's, not closed here
	dirty_segs_.erase(id);
	remote_segs_[{origin, origin_segment}] = id;
	remote_sessions_[{origin, origin_session}] = g.session;
	next_remote_session_ = std::max(next_remote_session_, g.session + 1);
}

bool CrowdMap::export_segment(std::uint64_t id, SegmentState &out) const
{
	auto it = segs_.find(id);
	if (it == segs_.end() || !it->second.origin.empty()) {
		return false;
	}
	const Segment &g = it->second;
	out = SegmentState{};
	out.segment = id;
	out.session = g.session;
	out.device = g.device;
	out.state = g.state;
	out.revision = g.updated_us;
	out.weight = g.weight;
	if (g.state != 2) {
		for (CellKey k : g.keys) {
			auto e = entries_.find(k);
			if (e == entries_.end()) {
				continue;
			}
			for (const Entry &x : e->second) {
				if (x.segment == id) {
					out.cells.emplace_back(k, x.sums);
				}
			}
		}
		std::sort(out.cells.begin(), out.cells.end(),
			  [](const auto &a, const auto &b) { return a.first < b.first; });
	}
	return true;
}

std::vector<std::uint64_t> CrowdMap::own_segments() const
{
	std::vector<std::uint64_t> ids;
	for (const auto &[id, g] : segs_) {
		if (g.origin.empty()) {
			ids.push_back(id);
		}
	}
	std::sort(ids.begin(), ids.end());
	return ids;
}

std::vector<std::uint64_t> CrowdMap::own_tombstones_before(std::uint64_t cutoff_us) const
{
	std::vector<std::uint64_t> ids;
	for (const auto &[id, g] : segs_) {
		if (g.origin.empty() && g.state == 2 && g.updated_us < cutoff_us) {
			ids.push_back(id);
		}
	}
	std::sort(ids.begin(), ids.end());
	return ids;
}

CrowdMap::RemoteVerdict CrowdMap::put_remote(const SegmentState &st, double factor,
					     std::uint64_t now_us)
{
	bool ok = !st.gateway.empty() && st.state >= 0 && st.state <= 2 &&
		  st.cells.size() <= p_.segment_max_cells && factor > 0 && factor <= 1 &&
		  std::isfinite(st.weight) && (st.state != 2 || st.cells.empty());
	for (std::size_t i = 1; i < st.cells.size(); i++) {
		ok = ok && st.cells[i - 1].first < st.cells[i].first; // sorted, no key twice
	}
	for (const auto &[k, c] : st.cells) {
		const double v[] = {c.n, c.c, c.s, c.mag, c.mag2, c.inc, c.inc2};
		for (double x : v) {
			ok = ok && std::isfinite(x);
		}
		for (double x : c.sector) {
			ok = ok && std::isfinite(x);
		}
		ok = ok && c.n >= 0;
	}
	if (!ok) {
		c_.remote_rejected++;
		return remote_rejected;
	}
	const auto key = std::make_pair(st.gateway, st.segment);
	auto r = remote_segs_.find(key);
	std::uint64_t id = 0;
	if (r != remote_segs_.end()) {
		id = r->second;
		if (st.revision <= segs_.at(id).revision) {
			c_.remote_stale++;
			return remote_stale;
		}
	} else {
		auto &ses = remote_sessions_[{st.gateway, st.session}];
		if (ses == 0) {
			ses = next_remote_session_++;
		}
		id = next_segment_++;
		Segment g{ses,    st.device, st.state,   0,          0,          st.weight, now_us,
			  now_us, {},        st.gateway, st.segment, st.session, 0};
		segs_.emplace(id, std::move(g));
		remote_segs_[key] = id;
	}
	Segment &g = segs_.at(id);
	// Replace the rows: out with the ones the new state no longer has, the others set.
	std::vector<CellKey> keys;
	keys.reserve(st.cells.size());
	for (const auto &kc : st.cells) {
		keys.push_back(kc.first);
	}
	for (CellKey k : g.keys) {
		if (std::find(keys.begin(), keys.end(), k) != keys.end()) {
			continue;
		}
		auto e = entries_.find(k);
		if (e != entries_.end()) {
			auto &v = e->second;
			v.erase(std::remove_if(v.begin(), v.end(),
					       [&](const Entry &x) { return x.segment == id; }),
				v.end());
		}
		dirty_rows_.insert({id, k});
		recompute_cell(k);
	}
	for (const auto &[k, c] : st.cells) {
		CellSums sums;
		sums.add(c, factor);
		auto &vec = entries_[k];
		Entry *e = nullptr;
		for (Entry &x : vec) {
			if (x.segment == id) {
				e = &x;
			}
		}
		if (e) {
			e->sums = sums;
		} else {
			vec.push_back({id, sums});
		}
		dirty_rows_.insert({id, k});
		recompute_cell(k);
	}
	if (st.state == 2 && g.state != 2) {
		c_.segments_rolled_back++;
	}
	g.keys = std::move(keys);
	g.state = st.state;
	g.weight = st.weight;
	g.revision = st.revision;
	g.updated_us = now_us;
	dirty_segs_.insert(id);
	c_.remote_applied++;
	changes_++;
	return remote_applied;
}

void CrowdMap::load_row(std::uint64_t segment, CellKey key, const CellSums &sums)
{
	auto sg = segs_.find(segment);
	if (sg == segs_.end() || sg->second.state == 2) {
		return;
	}
	entries_[key].push_back({segment, sums});
	sg->second.keys.push_back(key);
	cells_[key].add(sums);
}

void CrowdMap::load_device(const std::string &device, double weight)
{
	weights_[device] = weight;
}

} // namespace lodestone::session
