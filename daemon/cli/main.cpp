// SPDX-License-Identifier: BSD-3-Clause
//
// lodestone: the command-line tool. One subcommand per job; each prints its own usage errors.
#include <cstdio>
#include <cstring>
#include <exception>

#include "cli/common.hpp"
#include "io/error.hpp"

namespace
{

int usage(FILE *f)
{
	std::fprintf(
		f,
		"usage: lodestone COMMAND [OPTIONS]\n"
		"commands:\n"
		"  replay     localize a recorded trace: --format slam3d --trace DIR --out "
		"FILE.csv\n"
		"             or a session recording: --format lodestone --trace FILE.lsr\n"
		"  map build  build a magnetic map from traces: --trace DIR ... --out MAP\n"
#ifdef LODESTONE_HAVE_EVAL
		"  eval       the paper's evaluation on simulated worlds: --scenario "
		"cafe|office|large|all\n"
		"             --seeds N [--radio] --json FILE --plots DIR\n"
		"  demo       the whole system on this machine, then the report: --out DIR\n"
#endif
#ifdef LODESTONE_HAVE_STORE
		"  device     add | list | revoke devices and tokens: --store FILE.db\n"
		"  beacon     import | list the beacon map: --store FILE.db\n"
		"  phone      simulate phones against lodestoned: --connect HOST:PORT --token T\n"
		"  recording  list | export session recordings: --store FILE.db\n"
		"  console    the live web console of what the gateways publish: --mqtt "
		"HOST:PORT\n"
		"             --listen HOST:PORT (default 127.0.0.1:8080); edits content with\n"
		"             --gateway HOST:PORT --token T\n"
#endif
	);
	return f == stderr ? 2 : 0;
}

} // namespace

int main(int argc, char **argv)
{
	using namespace lodestone::cli;
	if (argc < 2) {
		return usage(stderr);
	}
	const char *cmd = argv[1];
	try {
		if (std::strcmp(cmd, "replay") == 0) {
			return cmd_replay(argc, argv);
		}
		if (std::strcmp(cmd, "map") == 0) {
			return cmd_map(argc, argv);
		}
#ifdef LODESTONE_HAVE_EVAL
		if (std::strcmp(cmd, "eval") == 0) {
			return cmd_eval(argc, argv);
		}
		if (std::strcmp(cmd, "demo") == 0) {
			return cmd_demo(argc, argv);
		}
#endif
#ifdef LODESTONE_HAVE_STORE
		if (std::strcmp(cmd, "device") == 0) {
			return cmd_device(argc, argv);
		}
		if (std::strcmp(cmd, "beacon") == 0) {
			return cmd_beacon(argc, argv);
		}
		if (std::strcmp(cmd, "phone") == 0) {
			return cmd_phone(argc, argv);
		}
		if (std::strcmp(cmd, "recording") == 0) {
			return cmd_recording(argc, argv);
		}
		if (std::strcmp(cmd, "console") == 0) {
			return cmd_console(argc, argv);
		}
#endif
		if (std::strcmp(cmd, "--help") == 0 || std::strcmp(cmd, "help") == 0) {
			return usage(stdout);
		}
		std::fprintf(stderr, "lodestone: unknown command '%s'\n", cmd);
		return usage(stderr);
	} catch (const HelpRequested &h) {
		std::fputs(h.what(), stdout);
		return 0;
	} catch (const UsageError &e) {
		std::fprintf(stderr, "%s\n", e.what());
		return 2;
	} catch (const lodestone::io::InputError &e) {
		std::fprintf(stderr, "lodestone %s: %s\n", cmd, e.what());
		return 1;
	} catch (const std::exception &e) {
		std::fprintf(stderr, "lodestone %s: error: %s\n", cmd, e.what());
		return 1;
	}
}
