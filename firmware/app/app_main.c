/* SPDX-License-Identifier: BSD-3-Clause */
/*
 * lodestone-beacon / lodestone-tag: one event loop around struct node on the Linux HAL.
 *
 *   lodestone-tag --config /etc/lodestone/tag.conf [--log-level debug] [--check-config]
 *   lodestone-tag --config /etc/lodestone/tag.conf --probe
 *
 * --probe brings the chip up once (test/hil/bringup.sh): device id at the slow SPI clock, OTP
 * calibration, PLL lock, device id again at the fast clock; prints one JSON line and exits 0
 * when everything answered, 1 otherwise.
 *
 * Exit status: 0 clean stop (SIGTERM, SIGINT), 1 runtime failure (device, socket), 2 bad usage
 * or a refused configuration file (the message names file, line and key).
 */
#define _GNU_SOURCE /* signalfd */
#include <errno.h>
#include <fcntl.h>
#include <poll.h>
#include <signal.h>
#include <stdbool.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/signalfd.h>
#include <unistd.h>

#include "app_main.h"
#include "config.h"
#include "dw1000_regs.h"
#include "hal_linux.h"
#include "log.h"
#include "node.h"
#include "can_backbone.h"
#include "relay_any.h"
#include "sdnotify.h"

#define VERSION          "0.1.0"
#define STATS_PERIOD_US  60000000u
#define DOWN_WATCHDOG_US 10000000u /* stop feeding the watchdog after 10 s without a chip */

static int read_file(const char *path, char *buf, size_t cap, size_t *len)
{
	int fd = open(path, O_RDONLY | O_CLOEXEC);
	size_t n = 0;

	if (fd < 0) {
		return -errno;
	}
	for (;;) {
		ssize_t r = read(fd, buf + n, cap - n);

		if (r < 0) {
			if (errno == EINTR) {
				continue;
			}
			int e = -errno;

			close(fd);
			return e;
		}
		if (r == 0) {
			break;
		}
		n += (size_t)r;
		if (n == cap) {
			close(fd);
			return -EFBIG;
		}
	}
	close(fd);
	*len = n;
	return 0;
}

static void notify(struct sdn *s, const char *msg, const struct lg *log)
{
	int ret = sdn_send(s, msg);

	if (ret != 0) {
		lg_printf(log, LG_WARN, "sd_notify %s: %s", msg, strerror(-ret));
	}
}

static void usage(const char *prog, FILE *f)
{
	fprintf(f,
		"usage: %s --config FILE [--log-level err|warn|info|debug] [--check-config]\n"
		"       %s --config FILE --probe\n"
		"       %s --version\n",
		prog, prog, prog);
}

/* --probe: one bring-up through the real HAL, then what the chip says about itself. */
static int probe(struct hal_linux *hal, const struct node_config *cfg)
{
	static struct dw1000 d;
	struct dw1000_config dc = cfg->dw;
	uint64_t id = 0;
	uint32_t part = 0, lot = 0, xtal = 0;
	int ret;

	memset(&d, 0, sizeof(d));
	dc.short_addr = cfg->id;
	ret = dw1000_init(&d, &hal_linux_ops, hal, &dc);
	if (ret == 0) {
		/* After bring-up the driver runs at the fast clock: these reads prove it. */
		if ((ret = dw1000_read_reg(&d, DW1000_DEV_ID, &id)) == 0 &&
		    (ret = dw1000_otp_read(&d, DW1000_OTP_PART_ID, &part)) == 0 &&
		    (ret = dw1000_otp_read(&d, DW1000_OTP_LOT_ID, &lot)) == 0) {
			ret = dw1000_otp_read(&d, DW1000_OTP_XTAL_TRIM, &xtal);
		}
	}
	printf("{\"ok\": %s, \"error\": \"%s\", \"device_id\": \"0x%08llX\", \"part_id\": %u, "
	       "\"lot_id\": %u, \"otp_ldotune\": %s, \"xtal_trim\": %u, \"pll_locked\": %s, "
	       "\"spi_slow_hz\": %u, \"spi_fast_hz\": %u, \"spi_errors\": %u}\n",
	       ret == 0 ? "true" : "false", ret == 0 ? "" : strerror(-ret), (unsigned long long)id,
	       (unsigned)part, (unsigned)lot, d.otp_ldotune ? "true" : "false",
	       (unsigned)d.xtal_trim, ret != -ETIMEDOUT && d.up ? "true" : "false",
	       (unsigned)(dc.spi_slow_hz ? dc.spi_slow_hz : 2000000u),
	       (unsigned)(dc.spi_fast_hz ? dc.spi_fast_hz : 20000000u),
	       (unsigned)d.stats.spi_errors);
	return ret == 0 ? 0 : 1;
}

static void log_stats(const struct node *n, const struct lg *log, uint64_t now)
{
	const struct twr *t = &n->twr;

	if (n->cfg->role == NODE_BEACON) {
		lg_printf(log, LG_INFO,
			  "stats: %u exchanges, %u timeouts, %u rx errors, %u foreign PAN, %u "
			  "malformed, %u resets",
			  t->stats.exchanges, t->stats.timeouts, n->dev.stats.rx_errors,
			  t->stats.foreign_pan, t->stats.malformed, n->stats.resets_detected);
		return;
	}
	for (unsigned i = 0; i < t->cfg.n_beacons; i++) {
		const struct twr_beacon_stats *b = &t->beacon[i];

		lg_printf(log, LG_INFO,
			  "beacon %u: %u attempts, %u ranges, %u timeouts, %u rx errors, %.1f "
			  "ranges/s",
			  b->addr, b->attempts, b->successes, b->timeouts, b->rx_errors,
			  twr_beacon_rate(t, i, now));
	}
}

/* What the remote-config and health callbacks need: the running node and its config. */
struct app {
	struct node_config *cfg;
	struct node *node;
	struct hal_linux *hal;
	struct relay *relay;
	const struct lg *log;
	uint64_t t0_us;
};

/* A configuration from the gateway (CAN) or the phone (BLE): restart the node with it. */
static int apply_config(void *ctx, const lodestone_v1_BeaconConfig *in)
{
	static struct node_config next;
	struct app *a = ctx;
	struct config_error err;
	char msg[256];
	int ret;

	if (node_config_apply_remote(a->cfg, in, &next, &err) != 0) {
		config_error_format(&err, msg, sizeof(msg));
		lg_printf(a->log, LG_WARN, "remote config refused: %s", msg);
		return -EINVAL;
	}
	if ((ret = node_stop(a->node)) != 0) {
		lg_printf(a->log, LG_WARN, "transceiver off failed: %s", strerror(-ret));
	}
	*a->cfg = next;
	if ((ret = node_start(a->node, a->cfg, &hal_linux_ops, a->hal, a->relay, a->log)) != 0) {
		/* The node retries its chip on its own (node_service); the config stands. */
		lg_printf(a->log, LG_WARN, "restart with config %u: %s",
			  (unsigned)in->config_version, strerror(-ret));
	}
	lg_printf(a->log, LG_INFO, "config version %u applied", (unsigned)in->config_version);
	return 0;
}

static void fill_health(void *ctx, lodestone_v1_BeaconHealth *h, uint64_t now_us)
{
	const struct app *a = ctx;
	const struct twr *t = &a->node->twr;

	h->id = a->cfg->id;
	h->uptime_ms = (now_us - a->t0_us) / 1000u;
	h->attempts = t->stats.exchanges;
	h->successes = a->node->stats.ranges;
	h->timeouts = t->stats.timeouts;
	h->rx_errors = a->node->dev.stats.rx_errors;
	h->resets = a->node->stats.resets_detected;
	h->config_version = a->cfg->config_version;
}

int app_main(enum node_role role, int argc, char **argv)
{
	static char text[CONFIG_MAX_TEXT + 1];
	static struct node_config cfg;
	static struct node node;
	static struct relay_any rs;
	static struct can_backbone can;
	const char *prog = role == NODE_TAG ? "lodestone-tag" : "lodestone-beacon";
	const char *path = NULL, *level = NULL;
	bool check_only = false, probe_only = false;
	struct config_error err;
	struct hal_linux hal;
	struct sdn sdn;
	struct lg log;
	size_t len = 0;
	int ret, status = 1, sfd = -1;
	bool relay_open = false, hal_open = false, can_open = false;
	struct app app = {.cfg = &cfg, .node = &node, .hal = &hal, .log = &log};

	memset(&sdn, 0, sizeof(sdn));
	sdn.fd = -1;
	for (int i = 1; i < argc; i++) {
		if (strcmp(argv[i], "--config") == 0 && i + 1 < argc) {
			path = argv[++i];
		} else if (strcmp(argv[i], "--log-level") == 0 && i + 1 < argc) {
			level = argv[++i];
		} else if (strcmp(argv[i], "--check-config") == 0) {
			check_only = true;
		} else if (strcmp(argv[i], "--probe") == 0) {
			probe_only = true;
		} else if (strcmp(argv[i], "--version") == 0) {
			printf("%s %s\n", prog, VERSION);
			return 0;
		} else if (strcmp(argv[i], "--help") == 0) {
			usage(prog, stdout);
			return 0;
		} else {
			fprintf(stderr, "%s: unknown argument '%s'\n", prog, argv[i]);
			usage(prog, stderr);
			return 2;
		}
	}
	if (path == NULL) {
		usage(prog, stderr);
		return 2;
	}
	if ((ret = read_file(path, text, sizeof(text) - 1, &len)) != 0) {
		fprintf(stderr, "%s: %s: %s\n", prog, path,
			ret == -EFBIG ? "larger than 64 KiB" : strerror(-ret));
		return 2;
	}
	if (node_config_parse(text, len, path, &cfg, &err) != 0) {
		char msg[256];

		config_error_format(&err, msg, sizeof(msg));
		fprintf(stderr, "%s: %s\n", prog, msg);
		return 2;
	}
	if (cfg.role != role) {
		fprintf(stderr, "%s: %s: key 'role': this program is the %s\n", prog, path,
			role == NODE_TAG ? "tag" : "beacon");
		return 2;
	}
	if (level != NULL) {
		int lv = lg_level_parse(level);

		if (lv < 0) {
			fprintf(stderr, "%s: --log-level: '%s' is not err, warn, info or debug\n",
				prog, level);
			return 2;
		}
		cfg.log_level = lv;
	}
	if (check_only) {
		printf("%s: ok: %s id %u, channel %u, %u MHz PRF, %u symbols, %u kb/s, reply %u "
		       "us, "
		       "slot %u of %u\n",
		       path, role == NODE_TAG ? "tag" : "beacon", cfg.id, cfg.dw.radio.channel,
		       cfg.dw.radio.prf_mhz, cfg.dw.radio.preamble_len, cfg.dw.radio.data_rate_kbps,
		       node_reply_us(&cfg), cfg.slot_index, cfg.slot_count);
		return 0;
	}
	lg_init(&log, STDERR_FILENO, cfg.log_level, cfg.name);

	/* SIGTERM / SIGINT come through a signalfd so the loop can poll() them. */
	sigset_t mask;

	sigemptyset(&mask);
	sigaddset(&mask, SIGTERM);
	sigaddset(&mask, SIGINT);
	sigaddset(&mask, SIGHUP);
	if (sigprocmask(SIG_BLOCK, &mask, NULL) != 0 ||
	    (sfd = signalfd(-1, &mask, SFD_CLOEXEC | SFD_NONBLOCK)) < 0) {
		lg_printf(&log, LG_ERR, "signalfd: %s", strerror(errno));
		goto out;
	}
	if ((ret = sdn_open(&sdn)) != 0) {
		lg_printf(&log, LG_WARN, "NOTIFY_SOCKET unusable: %s", strerror(-ret));
	}
	struct hal_linux_config hc = {
		.spi_device = cfg.spi_device,
		.gpio_chip = cfg.gpio_chip,
		.irq_line = cfg.irq_line,
		.reset_line = cfg.reset_line,
		.consumer = prog,
	};

	if ((ret = hal_linux_open(&hal, &hc)) != 0) {
		lg_printf(&log, LG_ERR, "cannot open %s / %s lines %u, %u: %s", cfg.spi_device,
			  cfg.gpio_chip, cfg.irq_line, cfg.reset_line, strerror(-ret));
		goto out;
	}
	hal_open = true;
	if (probe_only) {
		status = probe(&hal, &cfg);
		goto out;
	}
	if (role == NODE_TAG && strcmp(cfg.relay, "none") != 0) {
		lodestone_v1_BeaconConfig now_cfg;

		node_config_to_remote(&cfg, &now_cfg);
		if ((ret = relay_any_open(&rs, cfg.relay, cfg.id, &now_cfg, apply_config, &app,
					  &log)) != 0) {
			lg_printf(&log, LG_ERR, "relay %s: %s", cfg.relay, strerror(-ret));
			goto out;
		}
		relay_open = true;
		app.relay = relay_any_relay(&rs);
	}
	(void)hal_linux_ops.time_us(&hal, &app.t0_us);
	if (role == NODE_BEACON && strcmp(cfg.can_interface, "none") != 0) {
		if ((ret = can_backbone_open(&can, cfg.can_interface, cfg.id, cfg.can_health_ms,
					     fill_health, apply_config, &app, &log)) != 0) {
			lg_printf(&log, LG_ERR, "can %s: %s", cfg.can_interface, strerror(-ret));
			goto out;
		}
		can_open = true;
	}
	if ((ret = node_start(&node, &cfg, &hal_linux_ops, &hal, app.relay, &log)) != 0) {
		lg_printf(&log, LG_ERR, "start failed: %s", strerror(-ret));
		goto out;
	}
	notify(&sdn, "READY=1\nSTATUS=ranging", &log);

	uint64_t now = 0, next = 0, wd_next = 0, stats_next = 0, down_since = 0;
	const uint64_t wd_every = sdn_watchdog_interval_us(&sdn);

	(void)hal_linux_ops.time_us(&hal, &now);
	stats_next = now + STATS_PERIOD_US;
	for (;;) {
		struct pollfd p[2 + RELAY_ANY_MAX_POLLFDS + 2];
		int np = 0;

		if ((ret = node_service(&node, &next)) != 0) {
			lg_printf(&log, LG_ERR, "service: %s", strerror(-ret));
		}
		(void)hal_linux_ops.time_us(&hal, &now);
		if (relay_open) {
			relay_any_service(&rs, now);
		}
		if (can_open) {
			can_backbone_service(&can, now);
		}
		if (now >= stats_next) {
			log_stats(&node, &log, now);
			stats_next = now + STATS_PERIOD_US;
		}
		/* Feed the watchdog while the chip works (or has not been down for long). */
		down_since = node.dev.up ? 0 : (down_since ? down_since : now);
		if (wd_every && now >= wd_next &&
		    (down_since == 0 || now - down_since < DOWN_WATCHDOG_US)) {
			notify(&sdn, "WATCHDOG=1", &log);
			wd_next = now + wd_every;
		}
		uint64_t wake = next;

		if (wd_every && wd_next < wake) {
			wake = wd_next;
		}
		if (stats_next < wake) {
			wake = stats_next;
		}
		if (can_open && can_backbone_next_us(&can) < wake) {
			wake = can_backbone_next_us(&can);
		}
		/* Level-held IRQ still high: service again without sleeping (unless the chip is
		 * failing, when the node's retry time paces us). The poll below still runs, with
		 * no timeout: an IRQ line that never drops (a chip with events back to back, a
		 * stuck line) must not starve SIGTERM or the relay clients. */
		const bool busy = node.dev.up && node.spi_error_run == 0 &&
				  hal_linux_ops.irq_wait(&hal, 0) == 0;
		p[np++] = (struct pollfd){.fd = sfd, .events = POLLIN};
		p[np++] = (struct pollfd){.fd = hal_linux_irq_fd(&hal), .events = POLLIN};
		if (relay_open) {
			np += relay_any_pollfds(&rs, &p[np], (int)(sizeof(p) / sizeof(p[0])) - np);
		}
		if (can_open) {
			np += can_backbone_pollfds(&can, &p[np],
						   (int)(sizeof(p) / sizeof(p[0])) - np);
		}
		int timeout_ms = -1;

		if (busy) {
			timeout_ms = 0;
		} else if (wake != UINT64_MAX) {
			timeout_ms = wake <= now ? 0 : (int)((wake - now + 999) / 1000);
		}
		if (poll(p, (nfds_t)np, timeout_ms) < 0 && errno != EINTR) {
			lg_printf(&log, LG_ERR, "poll: %s", strerror(errno));
			goto out;
		}
		if (p[0].revents & POLLIN) {
			struct signalfd_siginfo si;

			if (read(sfd, &si, sizeof(si)) == (ssize_t)sizeof(si)) {
				lg_printf(&log, LG_INFO, "signal %u: stopping", si.ssi_signo);
				break;
			}
		}
		if (p[1].revents & POLLIN) {
			(void)hal_linux_irq_ack(&hal);
		}
	}
	notify(&sdn, "STOPPING=1", &log);
	log_stats(&node, &log, now);
	if ((ret = node_stop(&node)) != 0) {
		lg_printf(&log, LG_WARN, "transceiver off failed: %s", strerror(-ret));
	}
	status = 0;
out:
	if (relay_open) {
		relay_any_close(&rs);
	}
	if (can_open) {
		can_backbone_close(&can);
	}
	if (hal_open) {
		hal_linux_close(&hal);
	}
	sdn_close(&sdn);
	if (sfd >= 0) {
		close(sfd);
	}
	if (status == 0) {
		lg_printf(&log, LG_INFO, "stopped");
	}
	return status;
}
