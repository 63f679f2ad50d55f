// SPDX-License-Identifier: BSD-3-Clause
//
// lodestoned --listen HOST:PORT --store FILE.db [--config FILE] [--mqtt HOST:PORT]
// The gateway service (service/server.hpp). Serves until SIGTERM or SIGINT; a missing store is
// created. `lodestoned --config-keys` prints every configuration key with its default, as a
// configuration file.
#include <csignal>
#include <cstdio>
#include <cstring>
#include <exception>

#include "cli/args.hpp"
#include "service/config.hpp"
#include "service/server.hpp"

namespace
{

int usage(FILE *f)
{
	std::fprintf(
		f, "usage: lodestoned --listen HOST:PORT --store FILE.db [--config FILE] "
		   "[--mqtt HOST:PORT]\n"
		   "       lodestoned --config-keys   (every configuration key and its default)\n");
	return f == stderr ? 2 : 0;
}

} // namespace

int main(int argc, char **argv)
{
	using namespace lodestone;
	if (argc == 2 && (std::strcmp(argv[1], "--help") == 0 || std::strcmp(argv[1], "-h") == 0)) {
		return usage(stdout);
	}
	if (argc == 2 && std::strcmp(argv[1], "--config-keys") == 0) {
		std::fputs(service::config_reference().c_str(), stdout);
		return 0;
	}
	try {
		const cli::Args a(
			"lodestoned", argc, argv, 1,
			{{"listen", true}, {"store", true}, {"config", true}, {"mqtt", true}});
		service::ServerOptions opt;
		opt.listen = a.required("listen");
		opt.store = a.required("store");
		opt.mqtt = a.get("mqtt", "");
		service::ServiceConfig cfg;
		if (a.has("config")) {
			cfg = service::load_config(a.required("config"));
		}
		// Signals go to the I/O thread's signalfd: block them before any thread starts.
		sigset_t set;
		sigemptyset(&set);
		sigaddset(&set, SIGTERM);
		sigaddset(&set, SIGINT);
		pthread_sigmask(SIG_BLOCK, &set, nullptr);
		std::signal(SIGPIPE, SIG_IGN);
		int rc = 0;
		{
			service::Server srv(cfg, opt);
			rc = srv.run();
		}
		std::fprintf(stderr, "lodestoned: stopped\n");
		return rc;
	} catch (const cli::HelpRequested &h) {
		std::fputs(h.what(), stdout);
		return 0;
	} catch (const cli::UsageError &e) {
		std::fprintf(stderr, "%s\n", e.what());
		return usage(stderr);
	} catch (const std::exception &e) {
		std::fprintf(stderr, "lodestoned: error: %s\n", e.what());
		return 1;
	}
}
