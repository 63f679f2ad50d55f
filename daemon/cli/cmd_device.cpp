// SPDX-License-Identifier: BSD-3-Clause
//
// lodestone device add --store FILE.db --id NAME [--role phone|console|admin]
//     Create a device; print its token on stdout and nothing else. The store keeps only the
//     token's SHA-256. A missing store is created.
// lodestone device list --store FILE.db [--calibrations]
//   --calibrations: the device calibrations lodestoned learned instead, one line per device and
//   platform calibration state: device,pb_x,pb_y,pb_z,b_x,b_y,b_z,observations,since_us,origin
//   (µT; since_us: since when the residual holds, the fitting gateway's clock, 0 if not known;
//   origin: empty for this gateway's own fits, else the gateway that shared it over MQTT)
// lodestone device revoke --store FILE.db --id NAME
//     The token stops working; a running lodestoned closes the device's sessions and takes its
//     map contributions out within a second or two.
//
// lodestone beacon import --store FILE.db (--deploy FILE.csv | --scenario NAME)
//     (NAME: the service's walker's rooms, or a world scenario: cafe, office, large, FILE.scn)
//     Put beacons (id,x,y,z per line, as slam3d's deploy.csv) into the store; positions are
//     kept in single precision, as BeaconInfo carries them.
// lodestone beacon list --store FILE.db [--health [--stale S]]
#include <cstdio>
#include <map>

#include "cli/common.hpp"
#include "io/error.hpp"
#include "io/slam3d.hpp"
#include "sim/scenario.hpp"
#ifdef LODESTONE_HAVE_EVAL
#include "scenario.hpp"
#endif
#include "store/store.hpp"

namespace lodestone::cli
{

int cmd_device(int argc, char **argv)
{
	const std::string sub = argc >= 3 ? argv[2] : "";
	if (sub == "add") {
		const Args a("lodestone device add", argc, argv, 3,
			     {{"store", true}, {"id", true}, {"role", true}});
		const std::string role = a.choice("role", {"phone", "console", "admin"}, "phone");
		session::Role r = session::Role::phone;
		session::parse_role(role, r);
		store::Store st(a.required("store"), store::Store::Mode::create);
		const std::string token = st.add_device(a.required("id"), r);
		std::printf("%s\n", token.c_str());
		return 0;
	}
	if (sub == "list") {
		const Args a("lodestone device list", argc, argv, 3,
			     {{"store", true}, {"calibrations", false}});
		store::Store st(a.required("store"), store::Store::Mode::read_only);
		if (a.has("calibrations")) {
			std::printf(
				"device,pb_x,pb_y,pb_z,b_x,b_y,b_z,observations,since_us,origin\n");
			auto row = [](const DeviceCalibration &c, const std::string &origin) {
				std::printf("%s,%.3f,%.3f,%.3f,%.3f,%.3f,%.3f,%.0f,%llu,%s\n",
					    c.device.c_str(), c.platform_bias[0],
					    c.platform_bias[1], c.platform_bias[2], c.hard_iron[0],
					    c.hard_iron[1], c.hard_iron[2], c.observations,
					    static_cast<unsigned long long>(c.since_us),
					    origin.c_str());
			};
			for (const auto &c : st.device_calibrations()) {
				row(c, "");
			}
			for (const auto &r : st.remote_calibrations()) {
				row(r.c, r.origin);
			}
			return 0;
		}
		std::printf("id,role,created_us,revoked_us,weight\n");
		for (const auto &d : st.devices()) {
			std::printf("%s,%s,%llu,%llu,%.4f\n", d.id.c_str(),
				    session::role_name(d.role),
				    static_cast<unsigned long long>(d.created_us),
				    static_cast<unsigned long long>(d.revoked_us), d.weight);
		}
		return 0;
	}
	if (sub == "revoke") {
		const Args a("lodestone device revoke", argc, argv, 3,
			     {{"store", true}, {"id", true}});
		store::Store st(a.required("store"), store::Store::Mode::existing);
		if (!st.revoke_device(a.required("id"), store::now_us())) {
			throw UsageError("lodestone device revoke: no such valid device '" +
					 a.required("id") + "'");
		}
		return 0;
	}
	throw UsageError("usage: lodestone device add --store FILE.db --id NAME "
			 "[--role phone|console|admin] | list --store FILE.db [--calibrations] | "
			 "revoke --store FILE.db --id NAME");
}

int cmd_beacon(int argc, char **argv)
{
	const std::string sub = argc >= 3 ? argv[2] : "";
	if (sub == "import") {
		const Args a("lodestone beacon import", argc, argv, 3,
			     {{"store", true}, {"deploy", true}, {"scenario", true}});
		std::vector<BeaconPos> b;
		if (a.has("deploy") == a.has("scenario")) {
			throw UsageError(
				"lodestone beacon import: give --deploy FILE or --scenario NAME");
		}
		if (a.has("scenario")) {
			try {
				b = sim::Scenario(a.required("scenario"), 1).beacons();
			} catch (const std::invalid_argument &e) {
#ifdef LODESTONE_HAVE_EVAL
				// a scenario of the world model (hw/sim/world: cafe, office, ...)
				try {
					const world::Scenario sc = world::load_scenario(
						world::find_scenario(a.required("scenario")));
					for (const auto &x : sc.beacons) {
						b.push_back({x.id, x.x, x.y, x.z});
					}
				} catch (const world::ScenarioError &) {
					throw UsageError(std::string("lodestone beacon import: ") +
								 e.what() +=
							 ", or a world scenario: cafe, office, "
							 "large, FILE.scn");
				}
#else
				throw UsageError(std::string("lodestone beacon import: ") +
						 e.what());
#endif
			}
		} else {
			// deploy.csv: the slam3d reader's own rules, without the rest of a trace
			const std::string path = a.required("deploy");
			FILE *f = std::fopen(path.c_str(), "r");
			if (!f) {
				throw io::InputError(path, 0, "cannot open");
			}
			char line[512];
			std::size_t no = 0;
			std::vector<std::string_view> fld;
			while (std::fgets(line, sizeof(line), f)) {
				no++;
				std::string l(line);
				while (!l.empty() && (l.back() == '\n' || l.back() == '\r')) {
					l.pop_back();
				}
				if (l.empty()) {
					continue;
				}
				io::split_csv(l, fld);
				unsigned long long id = 0;
				double x = 0, y = 0, z = 0;
				if (fld.size() < 4 || !io::parse_uint(fld[0], id) ||
				    !io::parse_double(fld[1], x) || !io::parse_double(fld[2], y) ||
				    !io::parse_double(fld[3], z) || id > 0xFFFFFFFFull) {
					std::fclose(f);
					throw io::InputError(path, no, "expected id,x,y,z");
				}
				b.push_back({static_cast<std::uint32_t>(id), x, y, z});
			}
			std::fclose(f);
		}
		store::Store st(a.required("store"), store::Store::Mode::create);
		st.begin();
		for (const auto &x : b) {
			lodestone_v1_BeaconInfo i{};
			i.id = x.id;
			i.has_position = true;
			i.position.x = static_cast<float>(x.x);
			i.position.y = static_cast<float>(x.y);
			i.position.z = static_cast<float>(x.z);
			st.put_beacon(i, store::now_us());
		}
		st.commit();
		std::fprintf(stderr, "beacon import: %zu beacons\n", b.size());
		return 0;
	}
	if (sub == "list") {
		const Args a("lodestone beacon list", argc, argv, 3,
			     {{"store", true}, {"health", false}, {"stale", true}});
		store::Store st(a.required("store"), store::Store::Mode::read_only);
		if (!a.has("health")) {
			std::printf("id,x,y,z,tx_antenna_delay,rx_antenna_delay,name\n");
			for (const auto &b : st.beacons()) {
				std::printf("%u,%.4f,%.4f,%.4f,%u,%u,%s\n", b.id, b.position.x,
					    b.position.y, b.position.z, b.tx_antenna_delay,
					    b.rx_antenna_delay, b.name);
			}
			return 0;
		}
		// --health: every beacon of the map and every one heard (a beacon on the bus that
		// the map lacks shows too), with its latest health as lodestoned stored it
		const double stale_s = a.number("stale", 10);
		if (!(stale_s > 0)) {
			throw UsageError("lodestone beacon list: --stale: expected seconds > 0");
		}
		// one row per beacon of the map or heard, in id order
		struct Entry {
			const char *name = "";
			bool in_map = false;
			const store::Store::BeaconHealthRow *row = nullptr;
		};
		const auto beacons = st.beacons();
		const auto health = st.beacon_health();
		std::map<std::uint32_t, Entry> by_id;
		for (const auto &b : beacons) {
			by_id[b.id].name = b.name;
			by_id[b.id].in_map = true;
		}
		for (const auto &h : health) {
			by_id[h.health.id].row = &h;
		}
		const std::uint64_t now = store::now_us();
		std::printf("id,name,status,age_s,uptime_s,attempts,successes,success_pct,timeouts,"
			    "rx_errors,resets,temperature_c,voltage_v,config_version\n");
		for (const auto &[id, e] : by_id) {
			if (!e.row) {
				std::printf("%u,%s,never,,,,,,,,,,,\n", id, e.name);
				continue;
			}
			const lodestone_v1_BeaconHealth &h = e.row->health;
			const double age =
				now > e.row->updated_us
					? static_cast<double>(now - e.row->updated_us) * 1e-6
					: 0.0;
			// ok: heard within --stale; not-in-map: heard, but the beacon map lacks it
			const char *status =
				age > stale_s ? "stale" : (e.in_map ? "ok" : "not-in-map");
			const double pct = h.attempts ? 100.0 * h.successes / h.attempts : 0.0;
			std::printf("%u,%s,%s,%.1f,%.1f,%u,%u,%.1f,%u,%u,%u,%.1f,%.2f,%u\n", id,
				    e.name, status, age, static_cast<double>(h.uptime_ms) * 1e-3,
				    h.attempts, h.successes, pct, h.timeouts, h.rx_errors, h.resets,
				    static_cast<double>(h.temperature_c),
				    static_cast<double>(h.voltage_v), h.config_version);
		}
		return 0;
	}
	throw UsageError("usage: lodestone beacon import --store FILE.db (--deploy FILE.csv | "
			 "--scenario NAME) | list --store FILE.db [--health [--stale S]]");
}

} // namespace lodestone::cli
