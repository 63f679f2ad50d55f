// SPDX-License-Identifier: BSD-3-Clause
//
// lodestone console [--mqtt HOST:PORT] [--listen HOST:PORT] [--prefix P] [--cell M]
//                   [--ca FILE [--cert FILE --key FILE]] [--user U [--password-file F]]
//                   [--seconds S] [--snapshot FILE.json] [--snapshot-html FILE.html] [--quiet]
//                   [--gateway HOST:PORT --token T [--gateway-ca FILE]] [--map-half-life-days D]
//     The web console: a live page of what the gateways publish to the broker (beacons and
//     their health, phones' poses and trails, the crowd map, shared content, gateways), served
//     at http://LISTEN/ (default 127.0.0.1:8080; console/console.hpp for the HTTP API).
//     --seconds: exit after that long (or at SIGTERM/SIGINT); then --snapshot writes /api/state
//     into FILE.json and --snapshot-html the page with that state in it, to open from a file.
//     --gateway: the page may create, move and delete content anchors, through that lodestoned
//     under --token (a console or admin token from `lodestone device add`), which every edit
//     must also carry (the page asks for it); --gateway-ca: TLS to it, verified with FILE.
//     --map-half-life-days: the half-life by which the page's map decays each published segment
//     from its revision, as a gateway decays another's; 0 shows the sums as published. Without
//     it, the one the gateways' map/version says (their map.half_life_days), 30 until then.
#include <cstdio>
#include <fstream>
#include <sstream>

#include "cli/common.hpp"
#include "console/console.hpp"

namespace lodestone::cli
{

int cmd_console(int argc, char **argv)
{
	const Args a("lodestone console", argc, argv, 2,
		     {{"mqtt", true},
		      {"listen", true},
		      {"prefix", true},
		      {"cell", true},
		      {"ca", true},
		      {"cert", true},
		      {"key", true},
		      {"user", true},
		      {"password-file", true},
		      {"seconds", true},
		      {"snapshot", true},
		      {"snapshot-html", true},
		      {"quiet", false},
		      {"gateway", true},
		      {"token", true},
		      {"gateway-ca", true},
		      {"map-half-life-days", true}});
	console::ConsoleOptions o;
	o.mqtt = a.get("mqtt", o.mqtt);
	o.listen = a.get("listen", o.listen);
	o.prefix = a.get("prefix", o.prefix);
	if (o.prefix.empty() || o.prefix.find_first_of("#+") != std::string::npos) {
		throw UsageError("lodestone console: --prefix: a topic level, without # or +");
	}
	o.cell_m = a.number("cell", o.cell_m);
	if (!(o.cell_m > 0.01 && o.cell_m < 100)) {
		throw UsageError("lodestone console: --cell: expected metres in (0.01, 100)");
	}
	o.ca_file = a.get("ca", "");
	o.cert_file = a.get("cert", "");
	o.key_file = a.get("key", "");
	o.username = a.get("user", "");
	if (a.has("password-file")) {
		std::ifstream f(a.required("password-file"));
		if (!f) {
			throw UsageError("lodestone console: --password-file " +
					 a.required("password-file") + ": cannot read");
		}
		std::getline(f, o.password);
	}
	o.seconds = a.number("seconds", 0);
	if (o.seconds < 0) {
		throw UsageError("lodestone console: --seconds: expected a duration >= 0");
	}
	o.snapshot = a.get("snapshot", "");
	o.snapshot_html = a.get("snapshot-html", "");
	o.quiet = a.has("quiet");
	o.gateway = a.get("gateway", "");
	o.token = a.get("token", "");
	o.gateway_ca = a.get("gateway-ca", "");
	o.map_half_life_days = a.number("map-half-life-days", o.map_half_life_days);
	o.map_half_life_given = a.has("map-half-life-days");
	if (!(o.map_half_life_days >= 0 && o.map_half_life_days <= 1e5)) {
		throw UsageError(
			"lodestone console: --map-half-life-days: expected days in [0, 1e5] "
			"(0: no decay)");
	}
	if (o.gateway.empty() != o.token.empty()) {
		throw UsageError("lodestone console: --gateway and --token go together");
	}
	if (!o.gateway_ca.empty() && o.gateway.empty()) {
		throw UsageError("lodestone console: --gateway-ca needs --gateway");
	}
	if (!o.gateway.empty() && o.gateway.rfind(':') == std::string::npos) {
		throw UsageError("lodestone console: --gateway: expected HOST:PORT, got '" +
				 o.gateway + "'");
	}
	return console::run_console(o);
}

} // namespace lodestone::cli
