/* SPDX-License-Identifier: BSD-3-Clause */
/*
 * The DW1000 driver against the register-level model (hw/sim), through the same HAL ops the
 * Linux backend implements. Behaviour is checked on the chip's registers and on what the
 * driver returns, not on call sequences.
 */
#include <errno.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <string.h>

#include <cmocka.h>

#include "dw1000.h"
#include "dw1000_model.h"
#include "sim_hal.h"
#include "twr_time.h"

struct bench {
	struct sim_sched sched;
	struct dw1000_model chip;
	struct sim_host host;
	struct dw1000 dev;
	struct dw1000_config cfg;
};

static void bench_open(struct bench *b, const struct dw1000_model_params *mp)
{
	struct dw1000_model_params p;
	struct sim_host_params hp;

	memset(b, 0, sizeof(*b));
	if (mp == NULL) {
		dw1000_model_params_default(&p);
		mp = &p;
	}
	assert_int_equal(sim_sched_init(&b->sched), 0);
	assert_int_equal(dw1000_model_init(&b->chip, mp, &b->sched, NULL, 0), 0);
	sim_host_params_default(&hp);
	sim_host_init(&b->host, &b->chip, &b->sched, &hp, 7, NULL, NULL);
	dw1000_radio_default(&b->cfg.radio);
	b->cfg.pan_id = 0xDECA;
	b->cfg.short_addr = 0x0101;
	b->cfg.tx_antenna_delay = 16436;
	b->cfg.rx_antenna_delay = 16436;
}

static void bench_close(struct bench *b)
{
	dw1000_model_free(&b->chip);
	sim_sched_free(&b->sched);
}

/* Let the chip's own events (TX start/end, timeouts) happen up to the host's time + dt. */
static void bench_run(struct bench *b, int64_t dt_ps)
{
	sim_sched_run_until(&b->sched, b->host.t_ps + dt_ps);
	if (b->host.t_ps < b->sched.now_ps) {
		b->host.t_ps = b->sched.now_ps;
	}
}

static int bench_init(struct bench *b)
{
	return dw1000_init(&b->dev, &sim_hal_ops, &b->host, &b->cfg);
}

static uint64_t model_reg(struct bench *b, enum dw1000_reg r)
{
	const uint8_t *p = dw1000_model_reg(&b->chip, r);
	uint64_t v = 0;
	size_t n = dw1000_regs[r].len > 8 ? 8 : dw1000_regs[r].len;

	for (size_t i = n; i-- > 0;) {
		v = (v << 8) | p[i];
	}
	return v;
}

static void test_bring_up_programs_every_tuning_register_for_channels_2_and_5(void **state)
{
	(void)state;
	static const struct dw1000_radio radios[] = {
		{.channel = 2,
		 .prf_mhz = 64,
		 .preamble_len = 128,
		 .preamble_code = 9,
		 .data_rate_kbps = 6800,
		 .smart_power = false},
		{.channel = 5,
		 .prf_mhz = 64,
		 .preamble_len = 128,
		 .preamble_code = 9,
		 .data_rate_kbps = 6800,
		 .smart_power = false},
		{.channel = 2,
		 .prf_mhz = 16,
		 .preamble_len = 1024,
		 .preamble_code = 3,
		 .data_rate_kbps = 850,
		 .smart_power = false},
		{.channel = 5,
		 .prf_mhz = 16,
		 .preamble_len = 256,
		 .preamble_code = 4,
		 .data_rate_kbps = 850,
		 .smart_power = false},
		{.channel = 5,
		 .prf_mhz = 64,
		 .preamble_len = 2048,
		 .preamble_code = 10,
		 .data_rate_kbps = 110,
		 .smart_power = false},
		{.channel = 2,
		 .prf_mhz = 64,
		 .preamble_len = 64,
		 .preamble_code = 12,
		 .data_rate_kbps = 6800,
		 .smart_power = true},
		{.channel = 5,
		 .prf_mhz = 16,
		 .preamble_len = 4096,
		 .preamble_code = 3,
		 .data_rate_kbps = 110,
		 .smart_power = false},
		{.channel = 2,
		 .prf_mhz = 16,
		 .preamble_len = 512,
		 .preamble_code = 4,
		 .data_rate_kbps = 850,
		 .smart_power = false},
	};

	for (size_t i = 0; i < sizeof(radios) / sizeof(radios[0]); i++) {
		struct bench b;
		struct dw1000_tuning t;

		bench_open(&b, NULL);
		b.cfg.radio = radios[i];
		assert_int_equal(bench_init(&b), 0);
		assert_int_equal(dw1000_tuning_for(&radios[i], &t), 0);
		assert_int_equal(model_reg(&b, DW1000_CHAN_CTRL), t.chan_ctrl);
		assert_int_equal(model_reg(&b, DW1000_AGC_TUNE1), t.agc_tune1);
		assert_int_equal(model_reg(&b, DW1000_AGC_TUNE2), 0x2502A907u);
		assert_int_equal(model_reg(&b, DW1000_DRX_TUNE2), t.drx_tune2);
		assert_int_equal(model_reg(&b, DW1000_DRX_TUNE1B), t.drx_tune1b);
		assert_int_equal(model_reg(&b, DW1000_LDE_CFG2), t.lde_cfg2);
		assert_int_equal(model_reg(&b, DW1000_LDE_REPC), t.lde_repc);
		assert_int_equal(model_reg(&b, DW1000_RF_TXCTRL), t.rf_txctrl);
		assert_int_equal(model_reg(&b, DW1000_TX_POWER), t.tx_power);
		assert_int_equal(model_reg(&b, DW1000_PANADR), 0xDECA0101u);
		assert_int_equal(model_reg(&b, DW1000_TX_ANTD), 16436);
		assert_int_equal(model_reg(&b, DW1000_LDE_RXANTD), 16436);
		/* The model saw the LDE load done right and nothing it had to refuse. */
		assert_true(b.chip.lde_loaded);
		assert_int_equal(b.chip.stats.violations, 0);
		assert_int_equal(b.chip.stats.garbage_reads, 0);
		assert_true(b.dev.up);
		bench_close(&b);
	}
}

static void test_bring_up_takes_ldotune_and_crystal_trim_from_otp(void **state)
{
	(void)state;
	struct bench b;

	bench_open(&b, NULL);
	assert_int_equal(bench_init(&b), 0);
	assert_true(b.dev.otp_ldotune);
	assert_int_equal(model_reg(&b, DW1000_LDOTUNE), 0x2828282828ull);
	assert_int_equal(b.dev.xtal_trim, 0x0F);
	assert_int_equal(model_reg(&b, DW1000_FS_XTALT), 0x60 | 0x0F);
	bench_close(&b);
}

static void test_blank_otp_keeps_ldotune_default_and_uses_mid_range_trim(void **state)
{
	(void)state;
	struct dw1000_model_params p;
	struct bench b;

	dw1000_model_params_default(&p);
	memset(p.otp, 0, sizeof(p.otp));
	bench_open(&b, &p);
	assert_int_equal(bench_init(&b), 0);
	assert_false(b.dev.otp_ldotune);
	assert_int_equal(model_reg(&b, DW1000_LDOTUNE), 0x8888888888ull);
	assert_int_equal(model_reg(&b, DW1000_FS_XTALT), 0x60 | 0x10);
	bench_close(&b);
}

static void test_fast_spi_before_pll_lock_reads_garbage_and_slow_reads_the_id(void **state)
{
	(void)state;
	struct bench b;
	uint64_t id;

	bench_open(&b, NULL);
	b.dev.ops = &sim_hal_ops;
	b.dev.ctx = &b.host;
	/* Release RSTn and read at once: the chip is in INIT on its 19.2 MHz clock. */
	assert_int_equal(sim_hal_ops.reset_set(&b.host, false), 0);
	b.dev.spi_hz = 20000000;
	assert_int_equal(dw1000_read_reg(&b.dev, DW1000_DEV_ID, &id), 0);
	assert_int_not_equal(id, DW1000_DEVICE_ID);
	assert_true(b.chip.stats.garbage_reads > 0);
	b.dev.spi_hz = 2000000;
	assert_int_equal(dw1000_read_reg(&b.dev, DW1000_DEV_ID, &id), 0);
	assert_int_equal(id, DW1000_DEVICE_ID);
	bench_close(&b);
}

static void test_pll_that_never_locks_is_a_timeout(void **state)
{
	(void)state;
	struct dw1000_model_params p;
	struct bench b;

	dw1000_model_params_default(&p);
	p.pll_lock_us = 1e9;
	bench_open(&b, &p);
	assert_int_equal(bench_init(&b), -ETIMEDOUT);
	assert_false(b.dev.up);
	bench_close(&b);
}

/* A HAL that returns a wrong device id: another SPI device on the bus. */
static int wrong_id_spi(void *ctx, uint32_t hz, const uint8_t *hdr, size_t hl, const uint8_t *tx,
			uint8_t *rx, size_t len)
{
	int ret = sim_hal_ops.spi_transfer(ctx, hz, hdr, hl, tx, rx, len);

	if (rx != NULL && hl == 1 && hdr[0] == 0x00) {
		rx[3] ^= 0x40;
	}
	return ret;
}

static void test_wrong_device_id_is_enodev(void **state)
{
	(void)state;
	struct bench b;
	struct dw1000_hal_ops ops = sim_hal_ops;

	ops.spi_transfer = wrong_id_spi;
	bench_open(&b, NULL);
	assert_int_equal(dw1000_init(&b.dev, &ops, &b.host, &b.cfg), -ENODEV);
	bench_close(&b);
}

static void test_every_failed_transfer_during_bring_up_is_eio(void **state)
{
	(void)state;
	struct bench b;

	bench_open(&b, NULL);
	assert_int_equal(bench_init(&b), 0);
	const uint64_t transfers = b.host.spi_calls;

	bench_close(&b);
	assert_true(transfers > 30);
	for (uint64_t n = 1; n <= transfers; n++) {
		bench_open(&b, NULL);
		b.host.fail_from = n;
		b.host.fail_count = 1;
		assert_int_equal(bench_init(&b), -EIO);
		assert_false(b.dev.up);
		assert_int_equal(b.dev.stats.spi_errors, 1);
		bench_close(&b);
	}
}

static void test_bad_configuration_is_einval(void **state)
{
	(void)state;
	struct bench b;

	bench_open(&b, NULL);
	b.cfg.radio.channel = 6;
	assert_int_equal(bench_init(&b), -EINVAL);
	b.cfg.radio.channel = 2;
	b.cfg.radio.preamble_code = 3; /* a 16 MHz code at 64 MHz PRF */
	assert_int_equal(bench_init(&b), -EINVAL);
	b.cfg.radio.preamble_code = 9;
	b.cfg.spi_fast_hz = 30000000;
	assert_int_equal(bench_init(&b), -EINVAL);
	b.cfg.spi_fast_hz = 0;
	b.cfg.spi_slow_hz = 8000000;
	assert_int_equal(bench_init(&b), -EINVAL);
	bench_close(&b);
}

static void test_delayed_tx_masks_low_9_bits_and_reports_what_the_chip_sends(void **state)
{
	(void)state;
	struct bench b;
	const uint8_t frame[12] = {0x41, 0x88, 1, 0xCA, 0xDE, 2, 0, 1, 0, 0xA1, 0, 0};
	uint64_t now, expected;
	struct dw1000_event ev;

	bench_open(&b, NULL);
	assert_int_equal(bench_init(&b), 0);
	assert_int_equal(dw1000_sys_time(&b.dev, &now), 0);
	assert_int_equal(now & 0x1FF, 0); /* SYS_TIME moves in 512-tick steps */
	const uint64_t dx = twr_ts_add(now, twr_us_to_ticks(1000)) | 0x1ABu;
	struct dw1000_tx tx = {
		.frame = frame, .len = sizeof(frame), .delayed = true, .dx_time = dx};

	assert_int_equal(dw1000_tx(&b.dev, &tx, &expected), 0);
	assert_int_equal(expected, twr_ts_add(dx & ~UINT64_C(0x1FF), 16436));
	bench_run(&b, 2 * SIM_PS_PER_US * 1000);
	assert_true(dw1000_model_irq(&b.chip));
	assert_int_equal(dw1000_poll(&b.dev, &ev), 0);
	assert_int_equal(ev.type, DW1000_EV_TX_DONE);
	assert_int_equal(ev.tx_ts, expected);
	assert_int_equal(dw1000_poll(&b.dev, &ev), 0);
	assert_int_equal(ev.type, DW1000_EV_NONE);
	assert_false(dw1000_model_irq(&b.chip)); /* drained: the level-held line dropped */
	bench_close(&b);
}

static void test_delayed_tx_in_the_past_or_too_close_is_refused_and_nothing_is_sent(void **state)
{
	(void)state;
	struct bench b;
	const uint8_t frame[12] = {0x41, 0x88};
	uint64_t now;

	bench_open(&b, NULL);
	assert_int_equal(bench_init(&b), 0);
	assert_int_equal(dw1000_sys_time(&b.dev, &now), 0);
	struct dw1000_tx tx = {.frame = frame, .len = sizeof(frame), .delayed = true};

	/* Past: HPDWARN. */
	tx.dx_time = twr_ts_add(now, -twr_us_to_ticks(100));
	assert_int_equal(dw1000_tx(&b.dev, &tx, NULL), -ETIME);
	/* Future but shorter than the preamble: TXPUTE. */
	assert_int_equal(dw1000_sys_time(&b.dev, &now), 0);
	tx.dx_time = twr_ts_add(now, twr_us_to_ticks(60));
	assert_int_equal(dw1000_tx(&b.dev, &tx, NULL), -ETIME);
	/* Injected lateness. */
	b.chip.fault.late_tx = 1;
	assert_int_equal(dw1000_sys_time(&b.dev, &now), 0);
	tx.dx_time = twr_ts_add(now, twr_us_to_ticks(2000));
	assert_int_equal(dw1000_tx(&b.dev, &tx, NULL), -ETIME);
	assert_int_equal(b.dev.stats.tx_late, 3);
	bench_run(&b, 20 * SIM_PS_PER_S);
	assert_int_equal(b.chip.stats.tx_frames, 0);
	assert_false(dw1000_model_irq(&b.chip));
	/* And the transmitter still works afterwards. */
	assert_int_equal(dw1000_sys_time(&b.dev, &now), 0);
	tx.dx_time = twr_ts_add(now, twr_us_to_ticks(2000));
	assert_int_equal(dw1000_tx(&b.dev, &tx, NULL), 0);
	bench_run(&b, 5 * SIM_PS_PER_US * 1000);
	assert_int_equal(b.chip.stats.tx_frames, 1);
	bench_close(&b);
}

static void test_spi_error_while_draining_leaves_the_event_pending(void **state)
{
	(void)state;
	struct bench b;
	const uint8_t frame[12] = {0x41, 0x88};
	struct dw1000_event ev;

	bench_open(&b, NULL);
	assert_int_equal(bench_init(&b), 0);
	struct dw1000_tx tx = {.frame = frame, .len = sizeof(frame)};

	assert_int_equal(dw1000_tx(&b.dev, &tx, NULL), 0);
	bench_run(&b, SIM_PS_PER_US * 1000);
	/* Fail the TX_TIME read (second transfer of poll). */
	b.host.fail_from = b.host.spi_calls + 2;
	b.host.fail_count = 1;
	assert_int_equal(dw1000_poll(&b.dev, &ev), -EIO);
	assert_true(dw1000_model_irq(&b.chip));
	assert_int_equal(dw1000_poll(&b.dev, &ev), 0);
	assert_int_equal(ev.type, DW1000_EV_TX_DONE);
	assert_int_equal(ev.tx_ts & 0x1FF, 16436 & 0x1FF); /* 512-tick grid + antenna delay */
	bench_close(&b);
}

static void test_rx_timeout_and_rx_error_reset_the_receiver(void **state)
{
	(void)state;
	struct bench b;
	struct dw1000_event ev;

	bench_open(&b, NULL);
	assert_int_equal(bench_init(&b), 0);
	assert_int_equal(dw1000_rx_enable(&b.dev, 500), 0);
	bench_run(&b, 600 * SIM_PS_PER_US);
	assert_int_equal(dw1000_poll(&b.dev, &ev), 0);
	assert_int_equal(ev.type, DW1000_EV_RX_TIMEOUT);
	assert_int_equal(b.dev.stats.rx_resets, 1);
	/* A spurious receive error: the model wedges the receiver until the driver resets it. */
	b.chip.fault.rx_error_rate_hz = 1e5;
	assert_int_equal(dw1000_rx_enable(&b.dev, 0), 0);
	bench_run(&b, 1000 * SIM_PS_PER_US);
	assert_true(b.chip.rx_wedged);
	assert_int_equal(dw1000_poll(&b.dev, &ev), 0);
	assert_int_equal(ev.type, DW1000_EV_RX_ERROR);
	assert_false(b.chip.rx_wedged);
	assert_int_equal(b.dev.stats.rx_resets, 2);
	assert_int_equal(dw1000_poll(&b.dev, &ev), 0);
	assert_int_equal(ev.type, DW1000_EV_NONE);
	assert_false(dw1000_model_irq(&b.chip));
	bench_close(&b);
}

static void test_health_check_sees_a_brownout_and_init_recovers(void **state)
{
	(void)state;
	struct bench b;
	bool reset_seen = true;

	bench_open(&b, NULL);
	assert_int_equal(bench_init(&b), 0);
	assert_int_equal(dw1000_health_check(&b.dev, &reset_seen), 0);
	assert_false(reset_seen);
	dw1000_model_brownout(&b.chip, b.host.t_ps);
	b.host.t_ps += 2000 * SIM_PS_PER_US; /* after INIT: SPI is fine, the registers are not */
	assert_int_equal(dw1000_health_check(&b.dev, &reset_seen), 0);
	assert_true(reset_seen);
	assert_false(b.dev.up);
	assert_int_equal(bench_init(&b), 0);
	assert_int_equal(dw1000_health_check(&b.dev, &reset_seen), 0);
	assert_false(reset_seen);
	assert_int_equal(b.dev.stats.inits, 2);
	assert_int_equal(b.dev.stats.health_resets_seen, 1);
	/* An SPI failure during the check is an error, not a verdict. */
	b.host.fail_from = b.host.spi_calls + 1;
	b.host.fail_count = 1;
	assert_int_equal(dw1000_health_check(&b.dev, &reset_seen), -EIO);
	bench_close(&b);
}

static void test_register_table_rows_are_consistent(void **state)
{
	(void)state;
	for (int i = 0; i < DW1000_REG_COUNT; i++) {
		const struct dw1000_reg_desc *a = &dw1000_regs[i];

		assert_non_null(a->name);
		assert_true(a->len > 0);
		assert_true(a->file < 0x40);
		assert_true(a->access != 0);
		assert_int_equal(dw1000_reg_find(a->file, a->sub, a->len), i);
		for (int j = i + 1; j < DW1000_REG_COUNT; j++) {
			const struct dw1000_reg_desc *c = &dw1000_regs[j];

			if (a->file == c->file) {
				assert_true(a->sub + a->len <= c->sub || c->sub + c->len <= a->sub);
			}
		}
	}
	assert_int_equal(dw1000_reg_find(0x0F, 4, 2), -1); /* runs past SYS_STATUS */
	assert_int_equal(dw1000_reg_find(0x05, 0, 1), -1); /* reserved file */
}

static void test_rx_power_formula_matches_the_manual(void **state)
{
	(void)state;
	float rx, fp;

	/* §4.7.2: C = 1000, N = 120, 64 MHz: 10 log10(1000 * 2^17 / 14400) - 121.74 = -82.15 */
	dw1000_rx_power(64, 1000, 2000, 2000, 2000, 120, &rx, &fp);
	assert_float_equal(rx, -82.148f, 0.01f);
	/* §4.7.1: F1..F3 = 2000, N = 120: 10 log10(3 * 4e6 / 14400) - 121.74 = -92.53 */
	assert_float_equal(fp, -92.532f, 0.01f);
	dw1000_rx_power(16, 1000, 0, 0, 0, 0, &rx, &fp);
	assert_true(rx < -150.0f);
}

static void test_carrier_integrator_sign_positive_means_remote_faster(void **state)
{
	(void)state;
	/* 10 ppm at channel 5: 64896 Hz / 3.7193 Hz per LSB = 17448 LSB, negative. */
	assert_float_equal(dw1000_car_int_ppm(-17448, 5, 6800), 10.0f, 0.01f);
	assert_float_equal(dw1000_car_int_ppm(17448 * 8, 5, 110), -10.0f, 0.02f);
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(test_bring_up_programs_every_tuning_register_for_channels_2_and_5),
		cmocka_unit_test(test_bring_up_takes_ldotune_and_crystal_trim_from_otp),
		cmocka_unit_test(test_blank_otp_keeps_ldotune_default_and_uses_mid_range_trim),
		cmocka_unit_test(test_fast_spi_before_pll_lock_reads_garbage_and_slow_reads_the_id),
		cmocka_unit_test(test_pll_that_never_locks_is_a_timeout),
		cmocka_unit_test(test_wrong_device_id_is_enodev),
		cmocka_unit_test(test_every_failed_transfer_during_bring_up_is_eio),
		cmocka_unit_test(test_bad_configuration_is_einval),
		cmocka_unit_test(test_delayed_tx_masks_low_9_bits_and_reports_what_the_chip_sends),
		cmocka_unit_test(
			test_delayed_tx_in_the_past_or_too_close_is_refused_and_nothing_is_sent),
		cmocka_unit_test(test_spi_error_while_draining_leaves_the_event_pending),
		cmocka_unit_test(test_rx_timeout_and_rx_error_reset_the_receiver),
		cmocka_unit_test(test_health_check_sees_a_brownout_and_init_recovers),
		cmocka_unit_test(test_register_table_rows_are_consistent),
		cmocka_unit_test(test_rx_power_formula_matches_the_manual),
		cmocka_unit_test(test_carrier_integrator_sign_positive_means_remote_faster),
	};

	return cmocka_run_group_tests(tests, NULL, NULL);
}
