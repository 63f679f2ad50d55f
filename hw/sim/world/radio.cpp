// SPDX-License-Identifier: BSD-3-Clause
#include "radio.hpp"

#include <cmath>
#include <cstdlib>
#include <cstring>
#include <functional>
#include <memory>

extern "C" {
#include "sim_channel.h"
#include "sim_node.h"
}

namespace lodestone::world
{

namespace
{

constexpr double kC = 299792458.0;
constexpr std::uint16_t kTagId0 = 0x100;

// One simulation: scheduler, channel and nodes (beacons 0..N-1, then tags).
class RadioSim
{
      public:
	using LinkFn = std::function<void(int a, int b, double t_s, sim_link_view *v)>;
	using RangeFn = std::function<void(int tag, const twr_range *rg,
					   const lodestone_v1_RangeReport *rep, double t_s)>;

	RadioSim(const std::vector<sim_pos> &beacons, const std::vector<sim_pos> &tags,
		 double rate_hz, double bias_m, std::uint64_t seed, LinkFn link, RangeFn range)
	    : link_(std::move(link)), range_(std::move(range)),
	      nb_(static_cast<int>(beacons.size()))
	{
		const int n = nb_ + static_cast<int>(tags.size());
		if (nb_ > TWR_MAX_BEACONS || tags.size() > 16 || n > SIM_CHANNEL_MAX_NODES) {
			throw ScenarioError(
				"radio level: a tag ranges with at most " +
				std::to_string(TWR_MAX_BEACONS) +
				" beacons (TWR_MAX_BEACONS) and a simulation holds 16 tags; "
				"this one has " +
				std::to_string(nb_) + " beacons and " +
				std::to_string(tags.size()) + " tags");
		}
		if (sim_sched_init(&sched_) != 0) {
			throw ScenarioError("radio level: out of memory");
		}
		sim_channel_params cp;
		sim_channel_params_default(&cp);
		if (sim_channel_init(&ch_, &sched_, &cp, sim_seed_mix(seed, 1)) != 0) {
			throw ScenarioError("radio level: out of memory");
		}
		sim_host_params hp;
		sim_host_params_default(&hp);
		sim_rng rng;
		sim_rng_seed(&rng, sim_seed_mix(seed, 2));
		nodes_.reset(new sim_node[static_cast<std::size_t>(n)]());
		tag_ctx_.resize(tags.size());
		// each end's physical antenna delays exceed the configured ones by a quarter of the
		// round trip's share of the bias (DS-TWR sees tx + rx of both ends, halved)
		const double antd_extra_ps = bias_m / (2 * kC) * 1e12;
		for (int i = 0; i < n; i++) {
			sim_node &s = nodes_[static_cast<std::size_t>(i)];
			const bool tag = i >= nb_;
			node_config_default(&s.cfg, tag ? NODE_TAG : NODE_BEACON);
			s.cfg.health_ms = 250;
			s.cfg.log_level = std::getenv("LODESTONE_RADIO_LOG") ? 5 : 0;
			if (tag) {
				const int k = i - nb_;
				s.cfg.id = static_cast<std::uint16_t>(kTagId0 + k);
				std::snprintf(s.cfg.name, sizeof(s.cfg.name), "tag-%d", k);
				for (int b = 0; b < nb_; b++) {
					s.cfg.beacons[b] = static_cast<std::uint16_t>(b + 1);
				}
				s.cfg.n_beacons = static_cast<std::uint8_t>(nb_);
				// an exchange attempt every 1/rate: the gap is what the exchange leaves
				twr_config tc;
				node_twr_config(&s.cfg, &tc);
				const double period_us = 1e6 / rate_hz;
				s.cfg.gap_us = period_us > tc.exchange_us + 100
						       ? static_cast<std::uint32_t>(period_us -
										    tc.exchange_us)
						       : 0;
				tag_ctx_[static_cast<std::size_t>(k)] = {this, k};
				s.on_range = &RadioSim::on_range;
				s.on_range_ctx = &tag_ctx_[static_cast<std::size_t>(k)];
			} else {
				s.cfg.id = static_cast<std::uint16_t>(i + 1);
				std::snprintf(s.cfg.name, sizeof(s.cfg.name), "beacon-%d", i + 1);
			}
			dw1000_model_params mp;
			dw1000_model_params_default(&mp);
			mp.seed = sim_seed_mix(seed, 100 + static_cast<std::uint64_t>(i));
			mp.ppm = 10.0 * (2.0 * sim_rng_uniform(&rng) - 1.0);
			mp.drift_ppm = 0.2;
			mp.drift_period_s = 45.0 + 30.0 * sim_rng_uniform(&rng);
			mp.drift_phase = 6.283185307179586 * sim_rng_uniform(&rng);
			mp.car_noise_ppm = 0.02;
			mp.tx_antenna_ps += antd_extra_ps;
			mp.rx_antenna_ps += antd_extra_ps;
			const double boot_ms = tag ? 30.0 + 50.0 * sim_rng_uniform(&rng)
						   : 20.0 * sim_rng_uniform(&rng);
			const sim_pos pos = tag ? tags[static_cast<std::size_t>(i - nb_)]
						: beacons[static_cast<std::size_t>(i)];
			if (sim_node_init(&s, i, &mp, &sched_, &ch_, &hp,
					  sim_seed_mix(seed, 200 + static_cast<std::uint64_t>(i)),
					  pos, static_cast<std::int64_t>(boot_ms * 1e9)) != 0) {
				throw ScenarioError("radio level: cannot set up node " +
						    std::to_string(i));
			}
			initialized_ = i + 1;
		}
		if (sim_channel_finalize(&ch_) != 0) {
			throw ScenarioError("radio level: out of memory");
		}
		sim_channel_set_hook(&ch_, &RadioSim::hook, this);
	}
	~RadioSim()
	{
		for (int i = 0; i < initialized_; i++) {
			sim_node_free(&nodes_[static_cast<std::size_t>(i)]);
		}
		sim_channel_free(&ch_);
		sim_sched_free(&sched_);
	}
	RadioSim(const RadioSim &) = delete;
	RadioSim &operator=(const RadioSim &) = delete;

	void run(double t_end_s)
	{
		const std::int64_t end = static_cast<std::int64_t>(t_end_s * 1e12);
		for (std::int64_t t = 0; t < end;) {
			t = std::min(end, t + INT64_C(100000) * SIM_PS_PER_US);
			sim_sched_run_until(&sched_, t);
		}
	}
	int beacons() const
	{
		return nb_;
	}
	sim_channel &channel()
	{
		return ch_;
	}
	const sim_node &node(int i) const
	{
		return nodes_[static_cast<std::size_t>(i)];
	}

      private:
	struct TagCtx {
		RadioSim *sim;
		int k;
	};
	static void hook(void *ctx, int a, int b, std::int64_t t_ps, sim_link_view *v)
	{
		auto *s = static_cast<RadioSim *>(ctx);
		s->link_(a, b, static_cast<double>(t_ps) * 1e-12, v);
	}
	static void on_range(void *ctx, const twr_range *rg, const lodestone_v1_RangeReport *rep)
	{
		auto *c = static_cast<TagCtx *>(ctx);
		const sim_node &n = c->sim->nodes_[static_cast<std::size_t>(c->sim->nb_) +
						   static_cast<std::size_t>(c->k)];
		c->sim->range_(c->k, rg, rep, static_cast<double>(n.host.t_ps) * 1e-12);
	}

	LinkFn link_;
	RangeFn range_;
	int nb_;
	int initialized_ = 0;
	sim_sched sched_{};
	sim_channel ch_{};
	std::unique_ptr<sim_node[]> nodes_;
	std::vector<TagCtx> tag_ctx_;
};

void apply(const Obstruction &o, sim_link_view *v)
{
	v->nlos = o.count > 0;
	v->nlos_mean_m = o.nlos_mean_m;
	v->extra_loss_db = o.loss_db;
}

} // namespace

int radio_max_beacons()
{
	return TWR_MAX_BEACONS;
}

std::vector<std::vector<RangeSample>> radio_ranges(const World &w,
						   const std::vector<const Trajectory *> &walks,
						   double t_end_s, std::uint64_t seed)
{
	const Scenario &sc = w.scenario();
	const Site &site = w.site();
	std::vector<sim_pos> bpos, tpos;
	for (const auto &b : sc.beacons) {
		bpos.push_back({b.x, b.y, b.z});
	}
	for (const auto *t : walks) {
		const TruthSample s = t->at(0);
		tpos.push_back({s.x, s.y, s.z});
	}
	const int nb = static_cast<int>(bpos.size());
	std::vector<std::vector<RangeSample>> out(walks.size());
	std::vector<std::uint8_t> nlos_now(walks.size() * bpos.size(), 0);
	RadioSim *simp = nullptr;
	auto pos_at = [&](int i, double t, TruthSample &s) {
		if (i < nb) {
			return false;
		}
		s = walks[static_cast<std::size_t>(i - nb)]->at(t);
		sim_channel_set_pos(&simp->channel(), i, {s.x, s.y, s.z});
		return true;
	};
	auto link = [&](int a, int b, double t, sim_link_view *v) {
		TruthSample sa, sb;
		const bool ta = pos_at(a, t, sa), tb = pos_at(b, t, sb);
		Obstruction o;
		if (ta && !tb) {
			o = phone_link(site, sa, sc.beacons[static_cast<std::size_t>(b)]);
			nlos_now[static_cast<std::size_t>(a - nb) * bpos.size() +
				 static_cast<std::size_t>(b)] = o.count > 0;
		} else if (tb && !ta) {
			o = phone_link(site, sb, sc.beacons[static_cast<std::size_t>(a)]);
			nlos_now[static_cast<std::size_t>(b - nb) * bpos.size() +
				 static_cast<std::size_t>(a)] = o.count > 0;
		} else {
			const sim_pos &pa = simp->channel().pos[a], &pb = simp->channel().pos[b];
			o = site.link({pa.x, pa.y, pa.z}, {pb.x, pb.y, pb.z});
		}
		apply(o, v);
	};
	std::vector<std::uint32_t> seq(walks.size(), 0);
	auto range = [&](int k, const twr_range *rg, const lodestone_v1_RangeReport *rep,
			 double t) {
		const int b = static_cast<int>(rg->beacon) - 1;
		if (b < 0 || b >= nb) {
			return;
		}
		RangeSample r;
		r.t = t;
		r.beacon = sc.beacons[static_cast<std::size_t>(b)].id;
		r.range_m = static_cast<double>(rep->range_mm) / 1000.0;
		r.nlos_hint = static_cast<double>(rep->quality.nlos);
		r.seq = ++seq[static_cast<std::size_t>(k)];
		r.true_m = sim_channel_distance(&simp->channel(), nb + k, b);
		r.nlos = nlos_now[static_cast<std::size_t>(k) * bpos.size() +
				  static_cast<std::size_t>(b)] != 0;
		out[static_cast<std::size_t>(k)].push_back(r);
	};
	RadioSim sim(bpos, tpos, sc.uwb.rate_hz, sc.uwb.bias_m, seed, link, range);
	simp = &sim;
	sim.run(t_end_s);
	// a walk that ended before t_end stands still at its end; drop what came after it
	for (std::size_t k = 0; k < walks.size(); k++) {
		auto &v = out[k];
		while (!v.empty() && v.back().t > walks[k]->duration()) {
			v.pop_back();
		}
	}
	return out;
}

FitRun radio_fit_run(const std::vector<FitLink> &links, double seconds, std::uint64_t seed,
		     double bias_m)
{
	std::vector<sim_pos> bpos;
	sim_rng rng;
	sim_rng_seed(&rng, sim_seed_mix(seed, 9));
	for (const auto &l : links) {
		const double az = 6.283185307179586 * sim_rng_uniform(&rng);
		bpos.push_back({l.d_m * std::cos(az), l.d_m * std::sin(az), 1.3});
	}
	const int nb = static_cast<int>(bpos.size());
	FitRun run;
	RadioSim *simp = nullptr;
	const RangeModel geom; // path loss only
	auto link = [&](int a, int b, double, sim_link_view *v) {
		const int beacon = a < nb ? (b < nb ? -1 : a) : b;
		if (beacon < 0) {
			v->nlos = false;
			return;
		}
		const FitLink &l = links[static_cast<std::size_t>(beacon)];
		v->nlos = l.nlos;
		v->nlos_mean_m = l.nlos_mean_m;
		v->extra_loss_db = l.loss_db;
	};
	auto range = [&](int, const twr_range *rg, const lodestone_v1_RangeReport *rep, double) {
		const int b = static_cast<int>(rg->beacon) - 1;
		if (b < 0 || b >= nb) {
			return;
		}
		const FitLink &l = links[static_cast<std::size_t>(b)];
		const double d = sim_channel_distance(&simp->channel(), nb, b);
		run.samples.push_back({geom.path_loss_db(d, l.nlos ? l.loss_db : 0),
				       static_cast<double>(rep->range_mm) / 1000.0 - d - bias_m,
				       l.nlos, static_cast<double>(rep->quality.nlos)});
	};
	// full rate (the rate only sets the gap between exchanges)
	RadioSim sim(bpos, {{0, 0, 1.3}}, 1e6, bias_m, seed, link, range);
	simp = &sim;
	sim.run(seconds);
	const sim_node &tag = sim.node(nb);
	for (int b = 0; b < nb; b++) {
		run.attempts.push_back(static_cast<double>(tag.fw.twr.beacon[b].attempts));
		run.successes.push_back(static_cast<double>(tag.fw.twr.beacon[b].successes));
	}
	return run;
}

} // namespace lodestone::world
