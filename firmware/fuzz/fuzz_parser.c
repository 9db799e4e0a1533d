/* libFuzzer: the serial parser and the master's order handling. */
#include <stdlib.h>
#include <string.h>
#include "fake_legs.h"
#include "hal_host.h"
#include "master.h"
#include "rp_crc.h"
#include "rp_parser.h"

#define REQUIRE(c)				\
	do {					\
		if (!(c))			\
			abort();		\
	} while (0)

static master_t m;

/*
 * Properties:
 * 1. every frame the parser accepts has a valid CRC, a declared TYPE and
 *    its LEN, is exactly the input bytes it came from, and re-seals to
 *    the same bytes (no corrupted frame is ever accepted);
 * 2. every input byte is accounted for: in a frame, counted as garbage,
 *    or still pending;
 * 3. whatever arrives, the master's references stay inside the active
 *    limits, the active configuration stays valid, no leg outputs a pulse
 *    outside the hard range, and everything the master sends is frames.
 */
static void check_parser(const uint8_t *data, size_t size)
{
	rp_parser_t p;
	uint8_t buf[RP_MAX_FRAME];
	size_t i, framed = 0;
	const uint8_t *f;

	rp_parser_init(&p);
	for (i = 0; i < size; i++) {
		rp_parser_push(&p, data[i]);
		while ((f = rp_parser_next(&p)) != 0) {
			uint8_t n = rp_frame_size(f);

			REQUIRE(f == p.buf);
			REQUIRE(rp_payload_len(f[RP_OFF_TYPE]) ==
				f[RP_OFF_LEN]);
			REQUIRE(rp_crc16(f + 2, (uint16_t)(n - 4)) ==
				rp_get_u16(f + n - 2));
			/* the buffer is always a suffix of the input */
			REQUIRE(p.n <= i + 1);
			REQUIRE(memcmp(f, data + i + 1 - p.n, n) == 0);
			memcpy(buf + RP_OFF_PAYLOAD, f + RP_OFF_PAYLOAD,
			       f[RP_OFF_LEN]);
			REQUIRE(rp_frame_seal(buf, f[RP_OFF_TYPE],
					      f[RP_OFF_SEQ]) == n);
			REQUIRE(memcmp(buf, f, n) == 0);
			framed += n;
		}
		REQUIRE(p.n < RP_MAX_FRAME || p.consume);
	}
	REQUIRE(framed + p.garbage_bytes + (size_t)(p.n - p.consume) == size);
	REQUIRE(p.frames_ok * RP_OVERHEAD <= framed);
}

static void check_master_invariants(void)
{
	unsigned i, leg;
	uint16_t w[3];

	for (i = 0; i < RP_NUM_SERVOS; i++) {
		REQUIRE(m.cfg.min[i] >= RP_PULSE_ABS_MIN_US);
		REQUIRE(m.cfg.max[i] <= RP_PULSE_ABS_MAX_US);
		REQUIRE(m.cfg.min[i] <= m.cfg.max[i]);
		REQUIRE(m.out_ref[i] >= m.cfg.min[i]);
		REQUIRE(m.out_ref[i] <= m.cfg.max[i]);
	}
	REQUIRE(m.cfg.watchdog_ms >= RP_WATCHDOG_MIN_MS);
	REQUIRE(m.cfg.watchdog_ms <= RP_WATCHDOG_MAX_MS);
	for (i = 0; i < RP_NUM_LEGS; i++)
		REQUIRE(m.mode[i] <= RP_REFLEX_MODE_MAX);
	for (leg = 0; leg < RP_NUM_LEGS; leg++) {
		fake_legs_widths((int)leg, w);
		for (i = 0; i < 3; i++)
			REQUIRE(w[i] == 0 || (w[i] >= RP_PULSE_ABS_MIN_US &&
					      w[i] <= RP_PULSE_ABS_MAX_US));
	}
}

static void check_master(const uint8_t *data, size_t size)
{
	static uint8_t out[HOST_UART_CAP];
	rp_parser_t p;
	size_t i, n;
	unsigned leg, j;
	uint16_t w[3];

	host_reset();
	fake_legs_init();
	master_init(&m);
	host_uart_feed(data, size);
	while (host.rx_pos < host.rx_len) {
		master_poll(&m);
		host.ms = (uint16_t)(host.ms + 7);
		check_master_invariants();
	}
	/* one more exchange: every leg that is free to follow now outputs
	 * exactly the master's clamped references */
	master_spi_cycle(&m);
	for (leg = 0; leg < RP_NUM_LEGS; leg++) {
		const leg_t *l = &fake_legs[leg].leg;

		if (l->blocked || l->relaxed || !l->have_refs || m.hold ||
		    m.wdg)
			continue;
		fake_legs_widths((int)leg, w);
		for (j = 0; j < 3; j++)
			REQUIRE(w[j] == m.out_ref[3 * leg + j]);
	}
	n = host_uart_take(out, sizeof(out));
	rp_parser_init(&p);
	for (i = 0; i < n; i++) {
		rp_parser_push(&p, out[i]);
		while (rp_parser_next(&p))
			;
	}
	REQUIRE(p.garbage_bytes == 0 && p.n - p.consume == 0);
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
	check_parser(data, size);
	check_master(data, size);
	return 0;
}
