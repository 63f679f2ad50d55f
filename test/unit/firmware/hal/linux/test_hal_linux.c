/* SPDX-License-Identifier: BSD-3-Clause */
/*
 * The Linux HAL through the real kernel interfaces, faked by umockdev in this process:
 * /dev/spidev0.0 answers SPI_IOC_MESSAGE with the simulated DW1000, /dev/gpiochip0 answers the
 * libgpiod v2 ioctls (the IRQ line request is a pipe the simulated chip's IRQ edges are written
 * into; the RSTn request is a second fake node whose SET_VALUES drives the chip's reset). The
 * real driver brings the chip up over that path.
 *
 * Must run under umockdev's preload library (ctest sets LD_PRELOAD); skipped otherwise.
 */
#define _GNU_SOURCE
#include <errno.h>
#include <fcntl.h>
#include <pthread.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <unistd.h>

#include <cmocka.h>
#include <linux/gpio.h>
#include <linux/spi/spidev.h>
#include <umockdev.h>

#include <signal.h>
#include <sys/ioctl.h>
#include <sys/socket.h>
#include <sys/un.h>

#include "app_main.h"
#include "dw1000.h"
#include "dw1000_model.h"
#include "hal_linux.h"
#include "ls_frame.h"
#include "ls_msg.h"
#include "sim_sched.h"

struct fake {
	pthread_mutex_t lock;
	struct sim_sched sched;
	struct dw1000_model chip;
	int64_t t0_ns;
	bool irq_prev;
	int irq_pipe[2];
	int reset_fd;         /* pre-opened fake node handed out for the RSTn request */
	uint64_t reset_flags; /* flags of the RSTn request */
	uint64_t irq_flags;
	unsigned reset_sets[2]; /* SET_VALUES with 0 / 1 */
	uint8_t mode;
	uint8_t bits;
	uint32_t max_hz;
	uint64_t transfers;
	uint64_t slow, fast;
	uint64_t fail_at; /* make that transfer fail with EIO */
	volatile bool stop;
	volatile bool storm; /* an IRQ edge every pump round: a line that never drops */
	pthread_t pump;
};

static struct fake F;

static int64_t now_ps(void)
{
	struct timespec ts;

	clock_gettime(CLOCK_MONOTONIC, &ts);
	return ((int64_t)ts.tv_sec * 1000000000 + ts.tv_nsec - F.t0_ns) * 1000;
}

/* Bring the model up to now and turn an IRQ rising edge into a v2 line event on the pipe. */
static void pump_locked(void)
{
	sim_sched_run_until(&F.sched, now_ps());
	bool irq = dw1000_model_irq(&F.chip);

	int queued = 0;

	if (F.storm && F.irq_pipe[0] >= 0 && ioctl(F.irq_pipe[0], FIONREAD, &queued) == 0 &&
	    queued < 16 * (int)sizeof(struct gpio_v2_line_event)) {
		F.irq_prev = false; /* (never more than 16 queued: the write must not block) */
	}
	if ((irq || F.storm) && !F.irq_prev) {
		struct gpio_v2_line_event e;

		memset(&e, 0, sizeof(e));
		e.timestamp_ns = (uint64_t)now_ps() / 1000;
		e.id = GPIO_V2_LINE_EVENT_RISING_EDGE;
		e.offset = 25;
		if (F.irq_pipe[1] >= 0) {
			ssize_t w = write(F.irq_pipe[1], &e, sizeof(e));

			(void)w;
		}
	}
	F.irq_prev = irq || F.storm;
}

static void *pump(void *arg)
{
	(void)arg;
	while (!F.stop) {
		struct timespec ts = {0, 50000};

		pthread_mutex_lock(&F.lock);
		pump_locked();
		pthread_mutex_unlock(&F.lock);
		nanosleep(&ts, NULL);
	}
	return NULL;
}

static gboolean spi_ioctl(UMockdevIoctlBase *base, UMockdevIoctlClient *client, gpointer user)
{
	(void)base;
	(void)user;
	unsigned long req = umockdev_ioctl_client_get_request(client);
	GError *err = NULL;
	/* The argument is the client's pointer; the struct behind it has _IOC_SIZE bytes. */
	UMockdevIoctlData *arg = umockdev_ioctl_data_resolve(umockdev_ioctl_client_get_arg(client),
							     0, _IOC_SIZE(req), &err);

	if (arg == NULL) {
		umockdev_ioctl_client_complete(client, -1, EFAULT);
		return TRUE;
	}
	if (req == SPI_IOC_WR_MODE) {
		F.mode = arg->data[0];
	} else if (req == SPI_IOC_WR_BITS_PER_WORD) {
		F.bits = arg->data[0];
	} else if (req == SPI_IOC_WR_MAX_SPEED_HZ) {
		memcpy(&F.max_hz, arg->data, 4);
	} else if (req == SPI_IOC_MESSAGE(2)) {
		struct spi_ioc_transfer x[2];
		uint8_t hdr[4], buf[1024];

		memcpy(x, arg->data, sizeof(x));
		assert_true(x[0].len <= sizeof(hdr) && x[1].len <= sizeof(buf));
		UMockdevIoctlData *h = umockdev_ioctl_data_resolve(
			arg, offsetof(struct spi_ioc_transfer, tx_buf), x[0].len, &err);

		memcpy(hdr, h->data, x[0].len);
		F.transfers++;
		if (x[0].speed_hz <= 3000000) {
			F.slow++;
		} else {
			F.fast++;
		}
		if (F.transfers == F.fail_at) {
			umockdev_ioctl_client_complete(client, -1, EIO);
			return TRUE;
		}
		pthread_mutex_lock(&F.lock);
		pump_locked();
		if (x[1].tx_buf != 0) {
			UMockdevIoctlData *t = umockdev_ioctl_data_resolve(
				arg,
				sizeof(struct spi_ioc_transfer) +
					offsetof(struct spi_ioc_transfer, tx_buf),
				x[1].len, &err);

			(void)dw1000_model_spi(&F.chip, now_ps(), x[1].speed_hz, hdr, x[0].len,
					       t->data, NULL, x[1].len);
		} else {
			UMockdevIoctlData *r = umockdev_ioctl_data_resolve(
				arg,
				sizeof(struct spi_ioc_transfer) +
					offsetof(struct spi_ioc_transfer, rx_buf),
				x[1].len, &err);

			(void)dw1000_model_spi(&F.chip, now_ps(), x[1].speed_hz, hdr, x[0].len,
					       NULL, buf, x[1].len);
			umockdev_ioctl_data_update(r, 0, buf, (gint)x[1].len);
		}
		pump_locked();
		pthread_mutex_unlock(&F.lock);
		umockdev_ioctl_client_complete(client, (glong)x[0].len + (glong)x[1].len, 0);
		return TRUE;
	} else {
		umockdev_ioctl_client_complete(client, -1, ENOTTY);
		return TRUE;
	}
	umockdev_ioctl_client_complete(client, 0, 0);
	return TRUE;
}

static gboolean chip_ioctl(UMockdevIoctlBase *base, UMockdevIoctlClient *client, gpointer user)
{
	(void)base;
	(void)user;
	unsigned long req = umockdev_ioctl_client_get_request(client);
	GError *err = NULL;
	UMockdevIoctlData *arg = umockdev_ioctl_data_resolve(umockdev_ioctl_client_get_arg(client),
							     0, _IOC_SIZE(req), &err);

	if (arg == NULL) {
		umockdev_ioctl_client_complete(client, -1, EFAULT);
		return TRUE;
	}
	if (req == GPIO_GET_CHIPINFO_IOCTL) {
		struct gpiochip_info ci;

		memset(&ci, 0, sizeof(ci));
		snprintf(ci.name, sizeof(ci.name), "gpiochip0");
		snprintf(ci.label, sizeof(ci.label), "pinctrl-bcm2835");
		ci.lines = 54;
		umockdev_ioctl_data_update(arg, 0, (guint8 *)&ci, sizeof(ci));
	} else if (req == GPIO_V2_GET_LINE_IOCTL) {
		struct gpio_v2_line_request r;

		memcpy(&r, arg->data, sizeof(r));
		if (r.num_lines != 1 || (r.offsets[0] != 24 && r.offsets[0] != 25)) {
			umockdev_ioctl_client_complete(client, -1, EINVAL);
			return TRUE;
		}
		if (r.offsets[0] == 25) {
			F.irq_flags = r.config.flags;
			r.fd = F.irq_pipe[0];
		} else {
			F.reset_flags = r.config.flags;
			r.fd = F.reset_fd;
			/* The initial output value: attrs carry it; ACTIVE = released. */
			pthread_mutex_lock(&F.lock);
			dw1000_model_reset_line(&F.chip, now_ps(), false);
			pthread_mutex_unlock(&F.lock);
		}
		umockdev_ioctl_data_update(arg, 0, (guint8 *)&r, sizeof(r));
	} else {
		umockdev_ioctl_client_complete(client, -1, ENOTTY);
		return TRUE;
	}
	umockdev_ioctl_client_complete(client, 0, 0);
	return TRUE;
}

static gboolean reset_ioctl(UMockdevIoctlBase *base, UMockdevIoctlClient *client, gpointer user)
{
	(void)base;
	(void)user;
	unsigned long req = umockdev_ioctl_client_get_request(client);
	GError *err = NULL;
	UMockdevIoctlData *arg = umockdev_ioctl_data_resolve(umockdev_ioctl_client_get_arg(client),
							     0, _IOC_SIZE(req), &err);

	if (arg == NULL) {
		umockdev_ioctl_client_complete(client, -1, EFAULT);
		return TRUE;
	}
	if (req == GPIO_V2_LINE_SET_VALUES_IOCTL) {
		struct gpio_v2_line_values v;

		memcpy(&v, arg->data, sizeof(v));
		bool high = (v.bits & 1) != 0;

		F.reset_sets[high]++;
		pthread_mutex_lock(&F.lock);
		dw1000_model_reset_line(&F.chip, now_ps(), !high);
		pthread_mutex_unlock(&F.lock);
		umockdev_ioctl_client_complete(client, 0, 0);
	} else {
		umockdev_ioctl_client_complete(client, -1, ENOTTY);
	}
	return TRUE;
}

static UMockdevTestbed *tb;

/* umockdev_in_mock_environment() looks at /sys and caches the answer, so it is false when asked
 * before the test bed exists; what matters is whether the preload library is loaded. */
static bool preloaded(void)
{
	const char *p = getenv("LD_PRELOAD");

	return p != NULL && strstr(p, "libumockdev-preload") != NULL;
}

static int setup(void **state)
{
	(void)state;
	GError *err = NULL;
	struct dw1000_model_params p;
	struct timespec ts;

	if (!preloaded()) {
		return 0;
	}
	memset(&F, 0, sizeof(F));
	clock_gettime(CLOCK_MONOTONIC, &ts);
	F.t0_ns = (int64_t)ts.tv_sec * 1000000000 + ts.tv_nsec;
	pthread_mutex_init(&F.lock, NULL);
	assert_int_equal(sim_sched_init(&F.sched), 0);
	dw1000_model_params_default(&p);
	assert_int_equal(dw1000_model_init(&F.chip, &p, &F.sched, NULL, 0), 0);
	tb = umockdev_testbed_new();
	assert_true(umockdev_testbed_add_from_string(
		tb,
		"P: /devices/platform/soc/20204000.spi/spi_master/spi0/spi0.0/spidev/spidev0.0\n"
		"N: spidev0.0\nE: DEVNAME=/dev/spidev0.0\nE: SUBSYSTEM=spidev\nA: dev=153:0\\n\n",
		&err));
	assert_true(umockdev_testbed_add_from_string(
		tb,
		"P: /devices/platform/soc/20200000.gpio/gpiochip0\nN: gpiochip0\n"
		"E: DEVNAME=/dev/gpiochip0\nE: SUBSYSTEM=gpio\nA: dev=254:0\\n\n",
		&err));
	assert_true(umockdev_testbed_add_from_string(
		tb,
		"P: /devices/virtual/misc/lodestone-reset-line\nN: lodestone-reset-line\n"
		"E: DEVNAME=/dev/lodestone-reset-line\nE: SUBSYSTEM=misc\nA: dev=10:200\\n\n",
		&err));
	UMockdevIoctlBase *spi = umockdev_ioctl_base_new();
	UMockdevIoctlBase *chip = umockdev_ioctl_base_new();
	UMockdevIoctlBase *rst = umockdev_ioctl_base_new();

	g_signal_connect(spi, "handle-ioctl", G_CALLBACK(spi_ioctl), NULL);
	g_signal_connect(chip, "handle-ioctl", G_CALLBACK(chip_ioctl), NULL);
	g_signal_connect(rst, "handle-ioctl", G_CALLBACK(reset_ioctl), NULL);
	assert_true(umockdev_testbed_attach_ioctl(tb, "/dev/spidev0.0", spi, &err));
	assert_true(umockdev_testbed_attach_ioctl(tb, "/dev/gpiochip0", chip, &err));
	assert_true(umockdev_testbed_attach_ioctl(tb, "/dev/lodestone-reset-line", rst, &err));
	F.irq_pipe[0] = F.irq_pipe[1] = -1;
	assert_int_equal(pthread_create(&F.pump, NULL, pump, NULL), 0);
	return 0;
}

static int teardown(void **state)
{
	(void)state;
	if (!preloaded()) {
		return 0;
	}
	F.stop = true;
	pthread_join(F.pump, NULL);
	g_object_unref(tb);
	dw1000_model_free(&F.chip);
	sim_sched_free(&F.sched);
	if (F.irq_pipe[1] >= 0) {
		close(F.irq_pipe[1]);
	}
	return 0;
}

/* Each line request hands out a fresh pipe (IRQ) and fake node (RSTn); the HAL closes both
 * when it releases the requests. */
static void prepare(void)
{
	pthread_mutex_lock(&F.lock);
	if (F.irq_pipe[1] >= 0) {
		close(F.irq_pipe[1]);
	}
	assert_int_equal(pipe2(F.irq_pipe, O_CLOEXEC), 0);
	F.irq_prev = dw1000_model_irq(&F.chip);
	pthread_mutex_unlock(&F.lock);
	F.reset_fd = open("/dev/lodestone-reset-line", O_RDWR | O_CLOEXEC);
	assert_true(F.reset_fd >= 0);
	memset(F.reset_sets, 0, sizeof(F.reset_sets));
}

static int open_hal(struct hal_linux *h, const struct hal_linux_config *c)
{
	prepare();
	return hal_linux_open(h, c);
}

static const struct hal_linux_config hc = {
	.spi_device = "/dev/spidev0.0",
	.gpio_chip = "/dev/gpiochip0",
	.irq_line = 25,
	.reset_line = 24,
	.consumer = "test",
};

static void config(struct dw1000_config *c)
{
	memset(c, 0, sizeof(*c));
	dw1000_radio_default(&c->radio);
	c->pan_id = 0xDECA;
	c->short_addr = 1;
	c->tx_antenna_delay = 16436;
	c->rx_antenna_delay = 16436;
}

static void test_driver_brings_the_chip_up_over_spidev_and_gpio(void **state)
{
	(void)state;
	struct hal_linux h;
	struct dw1000 d;
	struct dw1000_config c;

	if (!preloaded()) {
		skip();
	}
	assert_int_equal(open_hal(&h, &hc), 0);
	/* spidev set up as the DW1000 needs it. */
	assert_int_equal(F.mode, SPI_MODE_0);
	assert_int_equal(F.bits, 8);
	assert_int_equal(F.max_hz, 20000000);
	/* RSTn: open-drain output; IRQ: input with rising edges. */
	assert_true(F.reset_flags & GPIO_V2_LINE_FLAG_OUTPUT);
	assert_true(F.reset_flags & GPIO_V2_LINE_FLAG_OPEN_DRAIN);
	assert_true(F.irq_flags & GPIO_V2_LINE_FLAG_INPUT);
	assert_true(F.irq_flags & GPIO_V2_LINE_FLAG_EDGE_RISING);
	config(&c);
	memset(&d, 0, sizeof(d));
	assert_int_equal(dw1000_init(&d, &hal_linux_ops, &h, &c), 0);
	assert_true(d.up);
	/* Reset pulled low once, released (high impedance) at request and after the pulse. */
	assert_int_equal(F.reset_sets[0], 1);
	assert_int_equal(F.reset_sets[1], 1);
	/* Slow clock until the PLL locked, fast afterwards. */
	assert_true(F.slow >= 10);
	assert_true(F.fast >= 20);
	assert_true(F.chip.lde_loaded);
	assert_int_equal(F.chip.stats.violations, 0);
	assert_int_equal(F.chip.stats.garbage_reads, 0);
	uint64_t pan;

	assert_int_equal(dw1000_read_reg(&d, DW1000_PANADR, &pan), 0);
	assert_int_equal(pan, 0xDECA0001u);
	hal_linux_close(&h);
}

static void test_irq_edge_wakes_the_wait_and_the_event_drains(void **state)
{
	(void)state;
	struct hal_linux h;
	struct dw1000 d;
	struct dw1000_config c;
	struct dw1000_event ev;
	const uint8_t frame[12] = {0x41, 0x88};

	if (!preloaded()) {
		skip();
	}
	assert_int_equal(open_hal(&h, &hc), 0);
	config(&c);
	memset(&d, 0, sizeof(d));
	assert_int_equal(dw1000_init(&d, &hal_linux_ops, &h, &c), 0);
	assert_int_equal(hal_linux_irq_ack(&h), 0);
	assert_int_equal(hal_linux_ops.irq_wait(&h, 2000), -ETIMEDOUT);
	struct dw1000_tx tx = {.frame = frame, .len = sizeof(frame)};

	assert_int_equal(dw1000_tx(&d, &tx, NULL), 0);
	/* The frame takes ~170 us on air; the pump turns TXFRS into an edge on the pipe. */
	assert_int_equal(hal_linux_ops.irq_wait(&h, 500000), 0);
	assert_true(h.edges >= 1);
	assert_int_equal(dw1000_poll(&d, &ev), 0);
	assert_int_equal(ev.type, DW1000_EV_TX_DONE);
	assert_int_equal(dw1000_poll(&d, &ev), 0);
	assert_int_equal(ev.type, DW1000_EV_NONE);
	hal_linux_close(&h);
}

static void test_spidev_error_is_eio_from_the_driver(void **state)
{
	(void)state;
	struct hal_linux h;
	struct dw1000 d;
	struct dw1000_config c;
	uint64_t v;

	if (!preloaded()) {
		skip();
	}
	assert_int_equal(open_hal(&h, &hc), 0);
	config(&c);
	memset(&d, 0, sizeof(d));
	assert_int_equal(dw1000_init(&d, &hal_linux_ops, &h, &c), 0);
	F.fail_at = F.transfers + 1;
	assert_int_equal(dw1000_read_reg(&d, DW1000_SYS_STATUS, &v), -EIO);
	assert_int_equal(d.stats.spi_errors, 1);
	assert_int_equal(dw1000_read_reg(&d, DW1000_DEV_ID, &v), 0);
	assert_int_equal(v, DW1000_DEVICE_ID);
	hal_linux_close(&h);
}

static void test_missing_devices_are_errno(void **state)
{
	(void)state;
	struct hal_linux h;
	struct hal_linux_config bad = hc;

	if (!preloaded()) {
		skip();
	}
	bad.spi_device = "/dev/spidev9.9";
	assert_int_equal(open_hal(&h, &bad), -ENOENT);
	close(F.reset_fd);
	bad = hc;
	bad.irq_line = 40; /* the fake chip refuses other lines */
	assert_int_equal(open_hal(&h, &bad), -EINVAL);
	close(F.irq_pipe[0]);
}

struct app_run {
	char *argv[4];
	int status;
};

static void *run_app(void *arg)
{
	struct app_run *r = arg;

	r->status = app_main(NODE_TAG, 3, r->argv);
	return NULL;
}

/* Wait up to @p ms for a datagram containing @p what on the notify socket. */
static bool notified(int fd, const char *what, int ms)
{
	for (int i = 0; i < ms / 10; i++) {
		char buf[256];
		ssize_t n = recv(fd, buf, sizeof(buf) - 1, MSG_DONTWAIT);

		if (n > 0) {
			buf[n] = '\0';
			if (strstr(buf, what) != NULL) {
				return true;
			}
			continue;
		}
		struct timespec ts = {0, 10000000};

		nanosleep(&ts, NULL);
	}
	return false;
}

/* The real lodestone-tag event loop (app_main) on the faked devices: bring-up, READY=1,
 * WATCHDOG=1 pings, the relay's Hello to a client, and a clean stop on SIGTERM. */
static void test_tag_program_notifies_relays_and_stops_cleanly_on_sigterm(void **state)
{
	(void)state;
	char conf[64], sock[64], notify[64], text[512];
	struct app_run run = {.status = -1};
	pthread_t th;

	if (!preloaded()) {
		skip();
	}
	snprintf(conf, sizeof(conf), "/tmp/lodestone-tag-test-%d.conf", (int)getpid());
	snprintf(sock, sizeof(sock), "/tmp/lodestone-tag-test-%d.sock", (int)getpid());
	snprintf(notify, sizeof(notify), "/tmp/lodestone-tag-notify-%d", (int)getpid());
	snprintf(text, sizeof(text),
		 "role = tag\nid = 256\nrelay = unix:%s\n[board]\nspi_device = /dev/spidev0.0\n"
		 "gpio_chip = /dev/gpiochip0\nirq_line = 25\nreset_line = 24\n[twr]\nbeacons = 1\n"
		 "[log]\nlevel = warn\n",
		 sock);
	FILE *f = fopen(conf, "w");

	assert_non_null(f);
	fputs(text, f);
	fclose(f);
	struct sockaddr_un a;
	int nfd = socket(AF_UNIX, SOCK_DGRAM, 0);

	memset(&a, 0, sizeof(a));
	a.sun_family = AF_UNIX;
	snprintf(a.sun_path, sizeof(a.sun_path), "%s", notify);
	unlink(notify);
	assert_int_equal(bind(nfd, (struct sockaddr *)&a, sizeof(a)), 0);
	setenv("NOTIFY_SOCKET", notify, 1);
	setenv("WATCHDOG_USEC", "200000", 1);
	unsetenv("WATCHDOG_PID");
	prepare();
	run.argv[0] = "lodestone-tag";
	run.argv[1] = "--config";
	run.argv[2] = conf;
	assert_int_equal(pthread_create(&th, NULL, run_app, &run), 0);
	assert_true(notified(nfd, "READY=1", 5000));
	assert_true(notified(nfd, "WATCHDOG=1", 2000));
	/* A relay client is greeted. */
	int c = socket(AF_UNIX, SOCK_STREAM, 0);

	snprintf(a.sun_path, sizeof(a.sun_path), "%s", sock);
	assert_int_equal(connect(c, (struct sockaddr *)&a, sizeof(a)), 0);
	uint8_t buf[256];
	struct timeval tv = {2, 0};

	setsockopt(c, SOL_SOCKET, SO_RCVTIMEO, &tv, sizeof(tv));
	ssize_t n = recv(c, buf, sizeof(buf), 0);
	struct ls_frame_decoder *dec = calloc(1, sizeof(*dec));
	struct ls_frame fr;
	size_t used;
	ls_envelope env;

	assert_true(n > 0);
	ls_frame_decoder_init(dec);
	assert_int_equal(ls_frame_decoder_feed(dec, buf, (size_t)n, &used, &fr), LS_FRAME_OK);
	assert_int_equal(ls_msg_decode(fr.payload, fr.len, &env), 0);
	assert_int_equal(env.which_body, lodestone_v1_Envelope_hello_tag);
	assert_string_equal(env.body.hello.device_id, "tag-256");
	free(dec);
	/* SIGTERM to the program's thread: STOPPING=1, exit status 0, socket file removed —
	 * with the IRQ line never dropping (events back to back, a stuck line), so the loop
	 * always has an event to service: it must still look at its signalfd. */
	F.storm = true;
	/* The program's thread blocks SIGTERM and reads it from its signalfd, as the process
	 * does under `systemctl stop`; nothing is terminated by the signal itself. */
	// NOLINTNEXTLINE(bugprone-bad-signal-to-kill-thread)
	assert_int_equal(pthread_kill(th, SIGTERM), 0);
	assert_true(notified(nfd, "STOPPING=1", 5000));
	assert_int_equal(pthread_join(th, NULL), 0);
	F.storm = false;
	assert_int_equal(run.status, 0);
	assert_int_equal(access(sock, F_OK), -1);
	close(c);
	close(nfd);
	unlink(notify);
	unlink(conf);
	unsetenv("NOTIFY_SOCKET");
	unsetenv("WATCHDOG_USEC");
}

/* Run `lodestone-tag --config CONF --probe` in this process; its stdout into @p out. */
static int probe_run(char *out, size_t cap)
{
	char conf[64], path[64];

	snprintf(conf, sizeof(conf), "/tmp/lodestone-probe-%d.conf", (int)getpid());
	snprintf(path, sizeof(path), "/tmp/lodestone-probe-%d.out", (int)getpid());
	FILE *f = fopen(conf, "w");

	assert_non_null(f);
	fputs("role = tag\nid = 256\n[twr]\nbeacons = 1\n[log]\nlevel = err\n", f);
	fclose(f);
	char *argv[] = {"lodestone-tag", "--config", conf, "--probe", NULL};

	fflush(stdout);
	int saved = dup(STDOUT_FILENO), fd = open(path, O_WRONLY | O_CREAT | O_TRUNC, 0600);

	assert_true(saved >= 0 && fd >= 0);
	dup2(fd, STDOUT_FILENO);
	close(fd);
	int status = app_main(NODE_TAG, 4, argv);

	fflush(stdout);
	dup2(saved, STDOUT_FILENO);
	close(saved);
	f = fopen(path, "r");
	assert_non_null(f);
	size_t n = fread(out, 1, cap - 1, f);

	out[n] = '\0';
	fclose(f);
	unlink(path);
	unlink(conf);
	return status;
}

/* --probe (test/hil/bringup.sh): one bring-up through spidev and GPIO, then the chip's own
 * answers; a chip that does not answer fails the probe with the driver's error. */
static void test_probe_reports_device_id_otp_and_pll_lock(void **state)
{
	(void)state;
	char out[512];

	if (!preloaded()) {
		skip();
	}
	prepare();
	assert_int_equal(probe_run(out, sizeof(out)), 0);
	assert_non_null(strstr(out, "\"ok\": true"));
	assert_non_null(strstr(out, "\"device_id\": \"0xDECA0130\""));
	assert_non_null(strstr(out, "\"pll_locked\": true"));
	assert_non_null(strstr(out, "\"spi_fast_hz\": 20000000"));
	/* The first SPI transfer fails: the probe says so and exits 1. */
	prepare();
	F.fail_at = F.transfers + 1;
	assert_int_equal(probe_run(out, sizeof(out)), 1);
	assert_non_null(strstr(out, "\"ok\": false"));
	F.fail_at = 0;
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(test_driver_brings_the_chip_up_over_spidev_and_gpio),
		cmocka_unit_test(test_irq_edge_wakes_the_wait_and_the_event_drains),
		cmocka_unit_test(test_spidev_error_is_eio_from_the_driver),
		cmocka_unit_test(test_missing_devices_are_errno),
		cmocka_unit_test(test_tag_program_notifies_relays_and_stops_cleanly_on_sigterm),
		cmocka_unit_test(test_probe_reports_device_id_otp_and_pll_lock),
	};

	if (!preloaded()) {
		fprintf(stderr, "test_hal_linux: not under umockdev's preload library; skipping\n");
	}
	return cmocka_run_group_tests(tests, setup, teardown);
}
