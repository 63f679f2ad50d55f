/* SPDX-License-Identifier: BSD-3-Clause */
/*
 * lodestone-sim: the firmware on simulated DW1000s, on virtual time.
 *
 *   lodestone-sim ranging --beacons N --tags M --distance-min A --distance-max B --ppm P
 *                 --seconds S --seed X [--no-noise] [--nlos-fraction F] --json FILE
 *
 * plus the radio and fault options listed by --help. Exit status: 0 success, 1 the run failed,
 * 2 bad usage (the message names the option).
 */
#define _GNU_SOURCE /* CLOCK_MONOTONIC */
#include <errno.h>
#include <poll.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <unistd.h>

#include "log.h"
#include "relay_any.h"
#include "sim_ranging.h"

/* --relay: tag 0's reports leave through a real relay, in real time. */
struct live {
	struct relay_any relay;
	struct lg log;
	double t0;
};

static double mono_s(void)
{
	struct timespec ts;

	clock_gettime(CLOCK_MONOTONIC, &ts);
	return (double)ts.tv_sec + (double)ts.tv_nsec * 1e-9;
}

/* Hold virtual time to the wall clock, servicing the relay meanwhile. The relay's clock is
 * the tag's (virtual) clock. */
static void pace(void *ctx, double virtual_s)
{
	struct live *l = ctx;

	for (;;) {
		struct pollfd p[RELAY_ANY_MAX_POLLFDS];
		double ahead = virtual_s - (mono_s() - l->t0);

		relay_any_service(&l->relay, (uint64_t)(virtual_s * 1e6));
		if (ahead <= 0) {
			return;
		}
		int n = relay_any_pollfds(&l->relay, p, RELAY_ANY_MAX_POLLFDS);

		(void)poll(p, (nfds_t)n, (int)(ahead * 1000.0) + 1);
	}
}

static void usage(FILE *f)
{
	fprintf(f,
		"usage: lodestone-sim ranging [options] --json FILE\n"
		"\n"
		"scenario\n"
		"  --beacons N           beacons (1-16, default 5)\n"
		"  --tags M              tags (1-16, default 1); more than one share slots (TDMA)\n"
		"  --distance-min A      nearest beacon [m] (default 1)\n"
		"  --distance-max B      farthest beacon [m] (default 30)\n"
		"  --ppm P               crystal tolerance: tags +P, beacons -P (default 20)\n"
		"  --ppm-random          draw every crystal in [-P, +P] instead\n"
		"  --seconds S           virtual time (default 10)\n"
		"  --seed X              random seed (default 1)\n"
		"  --no-noise            no random noise anywhere\n"
		"  --nlos-fraction F     fraction of tag-beacon links that are NLOS (default 0)\n"
		"  --los-std M           LOS range noise std [m] (default 0.05)\n"
		"radio (both ends)\n"
		"  --channel C  --prf MHZ  --preamble LEN  --code PCODE  --rate KBPS\n"
		"  --reply-us US         reply time RMARKER to RMARKER (default: from the "
		"airtime)\n"
		"  --no-tdma             several tags without slots (they collide)\n"
		"  --slot-us US          TDMA slot length (default 40000)\n"
		"  --gap-us US           tags pause between exchanges (default 0)\n"
		"faults (NODE: beacons 0..N-1, tags N..N+M-1)\n"
		"  --brownout NODE@T     chip of NODE browns out at T s\n"
		"  --fail-spi NODE@T[xK] K SPI transfers of NODE fail from T s (default K=1)\n"
		"  --late-tx NODE@T[xK]  the next K delayed TX of NODE are late from T s\n"
		"  --rx-error-rate HZ    spurious RX errors on every chip while listening\n"
		"  --rx-error-prob P     every good reception turns into an RX error with prob. P\n"
		"output\n"
		"  --json FILE           results (required; - for stdout)\n"
		"  --log LEVEL           firmware log level on stderr: err, warn, info, debug\n"
		"  --relay SPEC          tag 0 relays its ranges live, in real time, as the tag\n"
		"                        program would: unix:PATH, tcp:HOST:PORT, hid:/dev/hidgN,\n"
		"                        ble:hciN\n"
		"  --quiet               no progress lines\n");
}

static int bad(const char *opt, const char *why)
{
	fprintf(stderr, "lodestone-sim: %s: %s (try --help)\n", opt, why);
	return 2;
}

static int num(const char *opt, const char *s, double lo, double hi, double *out)
{
	char *end;

	if (s == NULL) {
		return bad(opt, "missing value");
	}
	errno = 0;
	double v = strtod(s, &end);

	if (errno != 0 || end == s || *end != '\0' || !(v >= lo && v <= hi)) {
		fprintf(stderr, "lodestone-sim: %s: '%s' is not a number in [%g, %g]\n", opt, s, lo,
			hi);
		return 2;
	}
	*out = v;
	return 0;
}

/* NODE@T[xK] */
static int fault_arg(const char *opt, const char *s, int *node, double *t, uint32_t *count)
{
	char buf[64];
	char *at, *x;
	double v = 0.0;

	if (s == NULL || strlen(s) >= sizeof(buf)) {
		return bad(opt, "expected NODE@SECONDS");
	}
	strcpy(buf, s);
	at = strchr(buf, '@');
	if (at == NULL) {
		return bad(opt, "expected NODE@SECONDS");
	}
	*at++ = '\0';
	x = strchr(at, 'x');
	if (x != NULL) {
		*x++ = '\0';
		if (num(opt, x, 1, 1e6, &v) != 0) {
			return 2;
		}
		*count = (uint32_t)v;
	}
	if (num(opt, buf, 0, 63, &v) != 0) {
		return 2;
	}
	*node = (int)v;
	return num(opt, at, 0, 1e6, t);
}

int main(int argc, char **argv)
{
	struct sim_ranging_opts o;
	struct sim_ranging_result r;
	const char *json = NULL, *relay = NULL;
	static struct live live;
	bool quiet = false;
	double v = 0.0;
	int ret;

	if (argc >= 2 && (strcmp(argv[1], "--help") == 0 || strcmp(argv[1], "-h") == 0)) {
		usage(stdout);
		return 0;
	}
	if (argc < 2 || strcmp(argv[1], "ranging") != 0) {
		usage(stderr);
		return 2;
	}
	sim_ranging_opts_default(&o);
	for (int i = 2; i < argc; i++) {
		const char *a = argv[i];
		const char *val = i + 1 < argc ? argv[i + 1] : NULL;
		int e = 0;

		if (strcmp(a, "--help") == 0) {
			usage(stdout);
			return 0;
		} else if (strcmp(a, "--no-noise") == 0) {
			o.noise = false;
			continue;
		} else if (strcmp(a, "--ppm-random") == 0) {
			o.ppm_random = true;
			continue;
		} else if (strcmp(a, "--no-tdma") == 0) {
			o.tdma = false;
			continue;
		} else if (strcmp(a, "--quiet") == 0) {
			quiet = true;
			continue;
		}
		i++;
		if (strcmp(a, "--beacons") == 0) {
			e = num(a, val, 1, 16, &v);
			o.beacons = (unsigned)v;
		} else if (strcmp(a, "--tags") == 0) {
			e = num(a, val, 1, 16, &v);
			o.tags = (unsigned)v;
		} else if (strcmp(a, "--distance-min") == 0) {
			e = num(a, val, 0.1, 1000, &o.dmin_m);
		} else if (strcmp(a, "--distance-max") == 0) {
			e = num(a, val, 0.1, 1000, &o.dmax_m);
		} else if (strcmp(a, "--ppm") == 0) {
			e = num(a, val, 0, 100, &o.ppm);
		} else if (strcmp(a, "--seconds") == 0) {
			e = num(a, val, 0.001, 1e6, &o.seconds);
		} else if (strcmp(a, "--seed") == 0) {
			e = num(a, val, 0, 9007199254740992.0, &v);
			o.seed = (uint64_t)v;
		} else if (strcmp(a, "--nlos-fraction") == 0) {
			e = num(a, val, 0, 1, &o.nlos_fraction);
		} else if (strcmp(a, "--los-std") == 0) {
			e = num(a, val, 0, 10, &o.los_std_m);
		} else if (strcmp(a, "--channel") == 0) {
			e = num(a, val, 1, 7, &v);
			o.radio.channel = (uint8_t)v;
		} else if (strcmp(a, "--prf") == 0) {
			e = num(a, val, 16, 64, &v);
			o.radio.prf_mhz = (uint8_t)v;
		} else if (strcmp(a, "--preamble") == 0) {
			e = num(a, val, 64, 4096, &v);
			o.radio.preamble_len = (uint16_t)v;
		} else if (strcmp(a, "--code") == 0) {
			e = num(a, val, 1, 24, &v);
			o.radio.preamble_code = (uint8_t)v;
		} else if (strcmp(a, "--rate") == 0) {
			e = num(a, val, 110, 6800, &v);
			o.radio.data_rate_kbps = (uint16_t)v;
		} else if (strcmp(a, "--reply-us") == 0) {
			e = num(a, val, 200, 100000, &v);
			o.reply_us = (uint32_t)v;
		} else if (strcmp(a, "--gap-us") == 0) {
			e = num(a, val, 0, 10000000, &v);
			o.gap_us = (uint32_t)v;
		} else if (strcmp(a, "--slot-us") == 0) {
			e = num(a, val, 1000, 1000000, &v);
			o.slot_us = (uint32_t)v;
		} else if (strcmp(a, "--brownout") == 0) {
			uint32_t k = 1;

			e = fault_arg(a, val, &o.brownout_node, &o.brownout_t, &k);
		} else if (strcmp(a, "--fail-spi") == 0) {
			e = fault_arg(a, val, &o.fail_spi_node, &o.fail_spi_t, &o.fail_spi_count);
		} else if (strcmp(a, "--late-tx") == 0) {
			e = fault_arg(a, val, &o.late_node, &o.late_t, &o.late_count);
		} else if (strcmp(a, "--rx-error-rate") == 0) {
			e = num(a, val, 0, 1e6, &o.rx_error_rate_hz);
		} else if (strcmp(a, "--rx-error-prob") == 0) {
			e = num(a, val, 0, 1, &o.rx_error_prob);
		} else if (strcmp(a, "--json") == 0) {
			if (val == NULL) {
				return bad(a, "missing file name");
			}
			json = val;
		} else if (strcmp(a, "--relay") == 0) {
			if (val == NULL || relay_kind_of(val) <= 0) {
				return bad(a,
					   "expected unix:PATH, tcp:HOST:PORT, hid:/dev/hidgN or "
					   "ble:hciN");
			}
			relay = val;
		} else if (strcmp(a, "--log") == 0) {
			static const char *const lv[] = {"err", "warn", "info", "debug"};
			static const int lvn[] = {3, 4, 6, 7};

			e = 2;
			for (int k = 0; val != NULL && k < 4; k++) {
				if (strcmp(val, lv[k]) == 0) {
					o.log_level = lvn[k];
					e = 0;
				}
			}
			if (e != 0) {
				return bad(a, "expected err, warn, info or debug");
			}
		} else {
			return bad(a, "unknown option");
		}
		if (e != 0) {
			return e;
		}
	}
	if (json == NULL) {
		return bad("--json", "required");
	}
	if (o.dmax_m < o.dmin_m) {
		return bad("--distance-max", "smaller than --distance-min");
	}
	int n = (int)(o.beacons + o.tags);

	if (o.brownout_node >= n || o.fail_spi_node >= n || o.late_node >= n) {
		return bad("fault", "NODE must be below beacons + tags");
	}
	if (o.radio.data_rate_kbps != 110 && o.radio.data_rate_kbps != 850 &&
	    o.radio.data_rate_kbps != 6800) {
		return bad("--rate", "must be 110, 850 or 6800");
	}
	o.progress = !quiet && o.seconds > 3.0 && relay == NULL;
	if (relay != NULL) {
		lodestone_v1_BeaconConfig none = lodestone_v1_BeaconConfig_init_zero;

		signal(SIGPIPE, SIG_IGN);
		lg_init(&live.log, STDERR_FILENO, o.log_level > LG_INFO ? o.log_level : LG_INFO,
			"sim-tag");
		none.id = 0x0100u; /* tag 0's short address in the simulation (TAG_ID0) */
		ret = relay_any_open(&live.relay, relay, none.id, &none, NULL, NULL, &live.log);
		if (ret != 0) {
			fprintf(stderr, "lodestone-sim: --relay %s: %s\n", relay, strerror(-ret));
			return 1;
		}
		o.tag_relay = relay_any_relay(&live.relay);
		o.pace = pace;
		o.pace_ctx = &live;
		o.chunk_us = 5000;
		live.t0 = mono_s();
	}
	ret = sim_ranging_run(&o, &r);
	if (relay != NULL) {
		relay_any_close(&live.relay);
	}
	if (ret == -EINVAL) {
		return bad("options",
			   "inconsistent radio or scenario settings (channel / PRF / code?)");
	}
	if (ret != 0) {
		fprintf(stderr, "lodestone-sim: run failed: %s\n", strerror(-ret));
		return 1;
	}
	FILE *f = strcmp(json, "-") == 0 ? stdout : fopen(json, "w");

	if (f == NULL) {
		fprintf(stderr, "lodestone-sim: %s: %s\n", json, strerror(errno));
		return 1;
	}
	ret = sim_ranging_json(&o, &r, f);
	if (f != stdout && fclose(f) != 0) {
		ret = -EIO;
	}
	if (ret != 0) {
		fprintf(stderr, "lodestone-sim: writing %s failed\n", json);
		return 1;
	}
	if (!quiet) {
		fprintf(stderr,
			"lodestone-sim: %llu ranges, %.1f /s per tag, bias %.4f m, std %.4f m, "
			"success %.3f, collisions %llu (%.1f s virtual in %.1f s)\n",
			(unsigned long long)r.ranges, r.ranges_per_s_per_tag, r.bias_m, r.std_m,
			r.success_rate, (unsigned long long)r.collisions, r.virtual_s, r.wall_s);
	}
	return 0;
}
