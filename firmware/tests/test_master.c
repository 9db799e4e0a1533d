/* Master logic end to end: serial orders in, six (fake) legs on SPI. */
#include <string.h>
#include "config.h"
#include "fake_legs.h"
#include "hal_host.h"
#include "master.h"
#include "ragno_protocol.h"
#include "rp_crc.h"
#include "rp_parser.h"
#include "runner.h"

static master_t m;
static uint8_t frame[RP_MAX_FRAME];
static uint8_t seqno;

static void boot(void)
{
	fake_legs_init();
	master_init(&m);
}

/* Sends one order (payload already in frame + 5) and runs the master. */
static void order(uint8_t type)
{
	uint8_t size = rp_frame_seal(frame, type, ++seqno);

	host_uart_feed(frame, size);
	do	/* the master takes MASTER_RX_BURST bytes a pass */
		master_poll(&m);
	while (host.rx_pos < host.rx_len);
}

static void set_refs(uint16_t pulse, uint8_t mode)
{
	unsigned i;

	for (i = 0; i < RP_NUM_SERVOS; i++)
		rp_put_u16(frame + 5 + RP_SET_REFS_PULSES_US_OFF + 2 * i,
			   (uint16_t)(pulse + i));
	for (i = 0; i < RP_NUM_LEGS; i++)
		frame[5 + RP_SET_REFS_MODES_OFF + i] = mode;
	order(RP_T_SET_REFS);
}

/* Parses what the master sent; returns the number of frames and keeps
 * the last one in `got`. */
static uint8_t got[RP_MAX_FRAME];
static unsigned replies(void)
{
	uint8_t out[4096];
	size_t n = host_uart_take(out, sizeof(out)), i;
	rp_parser_t p;
	const uint8_t *f;
	unsigned frames = 0;

	rp_parser_init(&p);
	for (i = 0; i < n; i++) {
		rp_parser_push(&p, out[i]);
		while ((f = rp_parser_next(&p)) != 0) {
			memcpy(got, f, rp_frame_size(f));
			frames++;
		}
	}
	return p.garbage_bytes ? 1000u : frames;
}

static const uint8_t *measure(void)
{
	order(RP_T_STATE_REQUEST);
	return replies() == 1 && got[RP_OFF_TYPE] == RP_T_MEASUREMENT ?
		got + RP_OFF_PAYLOAD : 0;
}

TEST(master_boots_relaxed_on_defaults)
{
	const uint8_t *p;
	uint16_t w[3];

	boot();
	p = measure();
	CHECK(p != 0);
	CHECK(p[RP_MEASUREMENT_STATUS_OFF] & RP_STATUS_NO_REFS);
	CHECK(p[RP_MEASUREMENT_STATUS_OFF] & RP_STATUS_CONFIG_DEFAULT);
	CHECK_EQ(p[RP_MEASUREMENT_ERRORS_OFF], 0);
	host.ms += MASTER_CYCLE_MS;
	master_poll(&m);
	fake_legs_widths(0, w);
	CHECK_EQ(w[0], 0);
}

TEST(master_set_refs_reach_all_legs_in_one_cycle)
{
	unsigned leg, j;
	unsigned long before;
	uint16_t w[3];

	boot();
	before = host.spi_bytes;
	set_refs(1000, RP_REFLEX_MODE_STANCE);
	CHECK_EQ(host.spi_bytes - before, RP_NUM_LEGS * LL_SIZE);
	CHECK_EQ(replies(), 0);			/* silent on success */
	for (leg = 0; leg < RP_NUM_LEGS; leg++) {
		fake_legs_widths((int)leg, w);
		for (j = 0; j < 3; j++)
			CHECK_EQ(w[j], 1000 + 3 * leg + j);
	}
	CHECK_EQ(m.refs_seq, seqno);
}

TEST(master_clamps_to_limits_and_flags_it)
{
	const uint8_t *p;
	uint16_t w[3];

	boot();
	set_refs(0, RP_REFLEX_MODE_STANCE);
	fake_legs_widths(0, w);
	CHECK_EQ(w[0], RP_PULSE_MIN_US);
	p = measure();
	CHECK(p != 0);
	CHECK(p[RP_MEASUREMENT_ERRORS_OFF] & RP_ERRORS_CLAMPED);
	CHECK_EQ(p[RP_MEASUREMENT_REFS_SEQ_OFF], seqno - 1);
	set_refs(65000, RP_REFLEX_MODE_STANCE);
	fake_legs_widths(5, w);
	CHECK_EQ(w[2], RP_PULSE_MAX_US);
	p = measure();
	CHECK(p != 0);
	CHECK(p[RP_MEASUREMENT_ERRORS_OFF] & RP_ERRORS_CLAMPED);
	/* latched errors are cleared by reporting them */
	p = measure();
	CHECK(p != 0);
	CHECK_EQ(p[RP_MEASUREMENT_ERRORS_OFF], 0);
}

static void put_config(int16_t off, uint16_t lo, uint16_t hi, uint16_t wd)
{
	unsigned i;
	uint8_t *p = frame + RP_OFF_PAYLOAD;

	for (i = 0; i < RP_NUM_SERVOS; i++) {
		rp_put_u16(p + RP_CONFIG_OFFSETS_US_OFF + 2 * i,
			   (uint16_t)(off + (int16_t)i));
		rp_put_u16(p + RP_CONFIG_MIN_US_OFF + 2 * i, lo);
		rp_put_u16(p + RP_CONFIG_MAX_US_OFF + 2 * i, hi);
	}
	rp_put_u16(p + RP_CONFIG_WATCHDOG_MS_OFF, wd);
}

TEST(master_config_is_applied_read_back_and_stored)
{
	uint8_t sent[RP_LEN_CONFIG];
	uint16_t w[3];
	int i;

	boot();
	put_config(-100, 1000, 2000, 300);
	memcpy(sent, frame + RP_OFF_PAYLOAD, RP_LEN_CONFIG);
	order(RP_T_CONFIG);
	CHECK_EQ(replies(), 1);
	CHECK_EQ(got[RP_OFF_TYPE], RP_T_ACK);
	CHECK_EQ(got[RP_OFF_PAYLOAD], RP_T_CONFIG);
	CHECK_EQ(got[RP_OFF_SEQ], seqno);
	set_refs(1500, RP_REFLEX_MODE_STANCE);
	fake_legs_widths(1, w);
	CHECK_EQ(w[0], 1500 + 3 - 100 + 3);	/* ref i + offset i */
	order(RP_T_CONFIG_READ);
	CHECK_EQ(replies(), 1);
	CHECK_EQ(got[RP_OFF_TYPE], RP_T_CONFIG_DATA);
	CHECK(memcmp(got + RP_OFF_PAYLOAD, sent, RP_LEN_CONFIG) == 0);
	CHECK_EQ(rp_get_u16(got + RP_OFF_PAYLOAD +
			    RP_CONFIG_DATA_CONFIG_CRC_OFF),
		 rp_crc16(sent, RP_LEN_CONFIG));
	CHECK_EQ(got[RP_OFF_PAYLOAD + RP_CONFIG_DATA_SOURCE_OFF],
		 RP_CONFIG_SOURCE_HOST);
	/* a second CONFIG while the EEPROM is written: BUSY */
	order(RP_T_CONFIG);
	CHECK_EQ(replies(), 1);
	CHECK_EQ(got[RP_OFF_TYPE], RP_T_NAK);
	CHECK_EQ(got[RP_OFF_PAYLOAD + 1], RP_NAK_CODE_BUSY);
	for (i = 0; i < 200; i++)
		master_poll(&m);
	CHECK(!m.ee_active);
	/* reboot: the stored copy comes back */
	master_init(&m);
	CHECK_EQ(m.cfg.source, RP_CONFIG_SOURCE_EEPROM);
	CHECK_EQ(m.cfg.watchdog_ms, 300);
	CHECK_EQ(m.cfg.offset[17], -100 + 17);
	CHECK_EQ(m.errors, 0);
}

TEST(master_corrupt_eeprom_falls_back_to_defaults)
{
	int i;

	boot();
	put_config(0, 800, 2200, 100);
	order(RP_T_CONFIG);
	for (i = 0; i < 200; i++)
		master_poll(&m);
	host.eeprom[MCFG_EE_HEAD + 5] ^= 0x01;
	master_init(&m);
	CHECK_EQ(m.cfg.source, RP_CONFIG_SOURCE_DEFAULTS);
	CHECK(m.errors & RP_ERRORS_EEPROM);
	CHECK_EQ(m.cfg.watchdog_ms, RP_WATCHDOG_DEFAULT_MS);
}

TEST(master_eeprom_write_failure_is_reported)
{
	int i;

	boot();
	host.eeprom_fail = 1;
	put_config(0, 800, 2200, 100);
	order(RP_T_CONFIG);
	for (i = 0; i < 200; i++)
		master_poll(&m);
	CHECK(m.errors & RP_ERRORS_EEPROM);
}

TEST(master_watchdog_holds_and_flags)
{
	const uint8_t *p;

	boot();
	set_refs(1500, RP_REFLEX_MODE_STANCE);
	host.ms += RP_WATCHDOG_DEFAULT_MS - 1;
	master_poll(&m);
	CHECK(!m.wdg);
	host.ms += 1;
	master_poll(&m);
	CHECK(m.wdg);
	/* the legs were told to hold */
	CHECK(fake_legs[0].leg.have_refs);
	p = measure();			/* a request does not re-arm it */
	CHECK(p != 0);
	CHECK(p[RP_MEASUREMENT_ERRORS_OFF] & RP_ERRORS_WATCHDOG_TRIPPED);
	CHECK(p[RP_MEASUREMENT_STATUS_OFF] & RP_STATUS_WATCHDOG);
	CHECK(m.wdg);
	set_refs(1500, RP_REFLEX_MODE_STANCE);	/* a servo order does */
	CHECK(!m.wdg);
}

/* A host that keeps polling but no longer commands (its controller died)
 * must see the watchdog trip: only servo orders re-arm it. */
TEST(master_watchdog_trips_while_the_host_polls)
{
	const uint8_t *p;
	unsigned t;

	boot();
	set_refs(1500, RP_REFLEX_MODE_STANCE);
	for (t = 0; t < RP_WATCHDOG_DEFAULT_MS; t += 20) {
		host.ms += 20;
		CHECK(measure() != 0);
		order(RP_T_VERSION);
		(void)replies();
	}
	CHECK(m.wdg);
	p = measure();
	CHECK(p != 0);
	CHECK(p[RP_MEASUREMENT_STATUS_OFF] & RP_STATUS_WATCHDOG);
	/* HOLD re-arms it (the legs hold anyway)... */
	order(RP_T_HOLD);
	(void)replies();
	CHECK(!m.wdg);
	/* ...and a CONFIG_READ does not */
	host.ms += RP_WATCHDOG_DEFAULT_MS;
	order(RP_T_CONFIG_READ);
	(void)replies();
	master_poll(&m);
	CHECK(m.wdg);
}

/* Before the first servo order the legs are relaxed: nothing to guard,
 * and a healthy boot reports no watchdog trip however long the host
 * only polls. */
TEST(master_watchdog_not_armed_before_the_first_order)
{
	const uint8_t *p;

	boot();
	host.ms += 5 * RP_WATCHDOG_DEFAULT_MS;
	master_poll(&m);
	p = measure();
	CHECK(p != 0);
	CHECK(!(p[RP_MEASUREMENT_STATUS_OFF] & RP_STATUS_WATCHDOG));
	CHECK(!(p[RP_MEASUREMENT_ERRORS_OFF] & RP_ERRORS_WATCHDOG_TRIPPED));
}

TEST(master_watchdog_survives_clock_wrap)
{
	boot();
	host.ms = 65500;
	master_init(&m);
	set_refs(1500, RP_REFLEX_MODE_STANCE);
	host.ms = (uint16_t)(host.ms + 100);	/* wraps past 0 */
	master_poll(&m);
	CHECK(!m.wdg);
	host.ms = (uint16_t)(host.ms + 200);
	master_poll(&m);
	CHECK(m.wdg);
}

TEST(master_hold_and_relax_are_acked)
{
	uint16_t w[3];

	boot();
	set_refs(1200, RP_REFLEX_MODE_STANCE);
	order(RP_T_HOLD);
	CHECK_EQ(replies(), 1);
	CHECK_EQ(got[RP_OFF_TYPE], RP_T_ACK);
	CHECK(m.hold);
	order(RP_T_RELAX);
	CHECK_EQ(replies(), 1);
	CHECK_EQ(got[RP_OFF_TYPE], RP_T_ACK);
	fake_legs_widths(2, w);
	CHECK_EQ(w[0] | w[1] | w[2], 0);
	set_refs(1300, RP_REFLEX_MODE_STANCE);	/* leaves hold and relax */
	fake_legs_widths(2, w);
	CHECK_EQ(w[0], 1306);
	CHECK(!m.hold);
	CHECK(!m.relaxed);
}

TEST(master_reflex_end_to_end)
{
	const uint8_t *p;
	uint16_t w[3];

	boot();
	set_refs(1500, RP_REFLEX_MODE_SWING);
	fake_legs_switch(3, 1);			/* leg 3 hits an obstacle */
	set_refs(1700, RP_REFLEX_MODE_SWING);
	fake_legs_widths(3, w);
	CHECK_EQ(w[0], 1509);			/* frozen */
	fake_legs_widths(2, w);
	CHECK_EQ(w[0], 1706);			/* others move on */
	p = measure();
	CHECK(p != 0);
	CHECK_EQ(p[RP_MEASUREMENT_BLOCKED_OFF], 1u << 3);
	CHECK_EQ(p[RP_MEASUREMENT_FOOT_SWITCHES_OFF], 1u << 3);
	/* the host releases leg 3 */
	memset(frame + 5 + RP_SET_REFS_MODES_OFF, RP_REFLEX_MODE_STANCE, 6);
	frame[5 + RP_SET_REFS_MODES_OFF + 3] = RP_REFLEX_MODE_RELEASE;
	order(RP_T_SET_REFS);
	fake_legs_widths(3, w);
	CHECK_EQ(w[0], 1709);
	p = measure();
	CHECK(p != 0);
	CHECK_EQ(p[RP_MEASUREMENT_BLOCKED_OFF], 0);
}

TEST(master_reports_pots_and_body_sensors)
{
	const uint8_t *p;
	int i;

	boot();
	fake_legs[4].leg.pot[1] = 777;
	host.adc[0] = 400;
	host.adc[1] = 401;
	host.adc[2] = 0x3FF;
	for (i = 0; i < 6; i++)
		master_poll(&m);
	set_refs(1500, RP_REFLEX_MODE_STANCE);
	set_refs(1500, RP_REFLEX_MODE_STANCE);
	p = measure();
	CHECK(p != 0);
	CHECK_EQ(rp_get_u16(p + RP_MEASUREMENT_POTS_OFF + 2 * 13), 777);
	CHECK_EQ(rp_get_u16(p + RP_MEASUREMENT_ACCEL_X_OFF), 400);
	CHECK_EQ(rp_get_u16(p + RP_MEASUREMENT_ACCEL_Y_OFF), 401);
	CHECK_EQ(rp_get_u16(p + RP_MEASUREMENT_GYRO_OFF), 0x3FF);
}

TEST(master_detects_faulty_leg_links)
{
	const uint8_t *p;

	boot();
	host.ms += MASTER_BOOT_MS;	/* past the boot window */
	master_poll(&m);
	fake_legs[1].dead = 1;
	fake_legs[2].flip_reply = 0x10;
	fake_legs[5].flip_cmd = 0x01;
	set_refs(1500, RP_REFLEX_MODE_STANCE);
	set_refs(1600, RP_REFLEX_MODE_STANCE);
	p = measure();
	CHECK(p != 0);
	CHECK_EQ(p[RP_MEASUREMENT_LEG_FAULTS_OFF],
		 (1u << 1) | (1u << 2) | (1u << 5));
	CHECK(p[RP_MEASUREMENT_ERRORS_OFF] & RP_ERRORS_LEG_LINK);
	/* leg 5 dropped every corrupt command: it never moved */
	CHECK(!fake_legs[5].leg.have_refs);
	fake_legs[2].flip_reply = 0;
	set_refs(1500, RP_REFLEX_MODE_STANCE);
	p = measure();
	CHECK(p != 0);
	CHECK_EQ(p[RP_MEASUREMENT_LEG_FAULTS_OFF], (1u << 1) | (1u << 5));
}

/* The legs start after the master: a fault in the first MASTER_BOOT_MS is
 * not an error (a healthy boot is clean); one that lasts beyond it is. */
TEST(master_boot_window_hides_legs_starting_up)
{
	const uint8_t *p;

	boot();
	fake_legs[3].dead = 1;		/* not up yet */
	host.ms += 20;
	master_poll(&m);		/* the periodic cycle */
	CHECK(m.leg_faults & (1u << 3));
	fake_legs[3].dead = 0;		/* up */
	host.ms += MASTER_BOOT_MS;
	p = measure();
	CHECK(p != 0);
	CHECK_EQ(p[RP_MEASUREMENT_ERRORS_OFF], 0);
	CHECK_EQ(p[RP_MEASUREMENT_LEG_FAULTS_OFF], 0);
	/* after the window a dead leg is an error again */
	fake_legs[3].dead = 1;
	p = measure();
	CHECK(p != 0);
	CHECK(p[RP_MEASUREMENT_ERRORS_OFF] & RP_ERRORS_LEG_LINK);
	CHECK_EQ(p[RP_MEASUREMENT_LEG_FAULTS_OFF], 1u << 3);
}

TEST(master_answers_version_and_ping)
{
	boot();
	order(RP_T_VERSION);
	CHECK_EQ(replies(), 1);
	CHECK_EQ(got[RP_OFF_TYPE], RP_T_VERSION_INFO);
	CHECK_EQ(got[RP_OFF_PAYLOAD + RP_VERSION_INFO_PROTOCOL_OFF],
		 RP_PROTOCOL_VERSION);
	CHECK_EQ(rp_get_u16(got + RP_OFF_PAYLOAD +
			    RP_VERSION_INFO_SCHEMA_CRC_OFF), RP_SCHEMA_CRC);
	rp_put_u32(frame + RP_OFF_PAYLOAD, 0xC0FFEE42u);
	order(RP_T_PING);
	CHECK_EQ(replies(), 1);
	CHECK_EQ(got[RP_OFF_TYPE], RP_T_PONG);
	CHECK_EQ(got[RP_OFF_SEQ], seqno);
	CHECK_EQ(rp_get_u32(got + RP_OFF_PAYLOAD), 0xC0FFEE42u);
}

TEST(master_full_tx_ring_drops_whole_replies)
{
	const uint8_t *p;

	boot();
	host.tx_free = RP_SIZE_MEASUREMENT - 1;
	order(RP_T_STATE_REQUEST);
	CHECK_EQ(replies(), 0);
	host.tx_free = 255;
	p = measure();
	CHECK(p != 0);
	CHECK(p[RP_MEASUREMENT_ERRORS_OFF] & RP_ERRORS_TX_OVERFLOW);
}

TEST(master_flags_garbage_and_uart_errors)
{
	static const uint8_t junk[] = {RP_SYNC0, RP_SYNC1, 0xEE, 1, 2, 3};
	const uint8_t *p;

	boot();
	host_uart_feed(junk, sizeof(junk));
	host.uart_errors = RP_ERRORS_RX_OVERFLOW;
	master_poll(&m);
	p = measure();
	CHECK(p != 0);
	CHECK(p[RP_MEASUREMENT_ERRORS_OFF] & RP_ERRORS_BAD_FRAME);
	CHECK(p[RP_MEASUREMENT_ERRORS_OFF] & RP_ERRORS_RX_OVERFLOW);
}

TEST(master_bounded_work_per_pass)
{
	uint8_t junk[300];
	unsigned kicks;

	boot();
	memset(junk, 0x00, sizeof(junk));
	host_uart_feed(junk, sizeof(junk));
	kicks = host.wdt_kicks;
	master_poll(&m);
	CHECK_EQ(host.rx_pos, MASTER_RX_BURST);
	CHECK_EQ(host.wdt_kicks, kicks + 1);
}

TEST(master_periodic_cycle_keeps_measurements_fresh)
{
	unsigned long before;

	boot();
	before = host.spi_bytes;
	host.ms += MASTER_CYCLE_MS - 1;
	master_poll(&m);
	CHECK_EQ(host.spi_bytes, before);
	host.ms += 1;
	master_poll(&m);
	CHECK_EQ(host.spi_bytes - before, RP_NUM_LEGS * LL_SIZE);
}
