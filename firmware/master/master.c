/* Master controller logic: the serial orders, the SPI legs, the sensors. */
#include <string.h>
#include "master.h"
#include "hal.h"
#include "rp_crc.h"
#include "version.h"

void master_init(master_t *m)
{
	uint8_t i;

	memset(m, 0, sizeof(*m));
	rp_parser_init(&m->parser);
	if (mcfg_load(&m->cfg))
		m->errors |= RP_ERRORS_EEPROM;
	for (i = 0; i < RP_NUM_SERVOS; i++)
		m->raw_ref[i] = m->out_ref[i] = RP_PULSE_NEUTRAL_US;
	for (i = 0; i < RP_NUM_LEGS; i++)
		m->mode[i] = RP_REFLEX_MODE_STANCE;
	m->last_order_ms = m->last_cycle_ms = m->boot_ms = hal_millis();
	m->booting = 1;
}

/* Offset and clamp every reference: nothing outside the configured limits
 * is ever handed to a leg. */
static void apply_refs(master_t *m)
{
	uint8_t i, clamped = 0;

	for (i = 0; i < RP_NUM_SERVOS; i++)
		m->out_ref[i] = mcfg_apply(&m->cfg, i, m->raw_ref[i],
					   &clamped);
	if (clamped && m->have_refs)
		m->errors |= RP_ERRORS_CLAMPED;
}

/* Queues the frame in m->tx (payload already written) whole, or not at
 * all: a torn frame would cost the host a resync. Returns 1 if queued. */
static uint8_t send(master_t *m, uint8_t type, uint8_t seq)
{
	uint8_t size = rp_frame_seal(m->tx, type, seq);

	if (hal_uart_tx_free() < size) {
		m->errors |= RP_ERRORS_TX_OVERFLOW;
		return 0;
	}
	hal_uart_write(m->tx, size);
	return 1;
}

static void ack(master_t *m, uint8_t order, uint8_t seq)
{
	m->tx[RP_OFF_PAYLOAD + RP_ACK_ORDER_OFF] = order;
	send(m, RP_T_ACK, seq);
}

static void nak(master_t *m, uint8_t order, uint8_t seq, uint8_t code)
{
	m->tx[RP_OFF_PAYLOAD + RP_NAK_ORDER_OFF] = order;
	m->tx[RP_OFF_PAYLOAD + RP_NAK_CODE_OFF] = code;
	send(m, RP_T_NAK, seq);
}

static uint8_t status(const master_t *m)
{
	uint8_t s = 0;

	if (m->wdg)
		s |= RP_STATUS_WATCHDOG;
	if (m->hold)
		s |= RP_STATUS_HOLD;
	if (m->relaxed)
		s |= RP_STATUS_RELAXED;
	if (m->cfg.source == RP_CONFIG_SOURCE_DEFAULTS)
		s |= RP_STATUS_CONFIG_DEFAULT;
	if (!m->have_refs)
		s |= RP_STATUS_NO_REFS;
	if (m->ee_active)
		s |= RP_STATUS_EEPROM_BUSY;
	return s;
}

static void send_measurement(master_t *m, uint8_t seq)
{
	uint8_t *p = m->tx + RP_OFF_PAYLOAD;
	uint8_t i;

	for (i = 0; i < RP_NUM_SERVOS; i++)
		rp_put_u16(p + RP_MEASUREMENT_POTS_OFF + 2 * i, m->pot[i]);
	p[RP_MEASUREMENT_FOOT_SWITCHES_OFF] = m->foot;
	rp_put_u16(p + RP_MEASUREMENT_ACCEL_X_OFF, m->accel_x);
	rp_put_u16(p + RP_MEASUREMENT_ACCEL_Y_OFF, m->accel_y);
	rp_put_u16(p + RP_MEASUREMENT_GYRO_OFF, m->gyro);
	p[RP_MEASUREMENT_BLOCKED_OFF] = m->blocked;
	p[RP_MEASUREMENT_LEG_FAULTS_OFF] = m->leg_faults;
	p[RP_MEASUREMENT_STATUS_OFF] = status(m);
	p[RP_MEASUREMENT_ERRORS_OFF] = m->errors;
	p[RP_MEASUREMENT_REFS_SEQ_OFF] = m->refs_seq;
	/* The latched errors are cleared only once they are on their way
	 * (a dropped reply sets TX_OVERFLOW and keeps them). */
	if (send(m, RP_T_MEASUREMENT, seq))
		m->errors = 0;
}

static void send_config(master_t *m, uint8_t seq)
{
	uint8_t *p = m->tx + RP_OFF_PAYLOAD;

	mcfg_to_payload(&m->cfg, p);
	rp_put_u16(p + RP_CONFIG_DATA_CONFIG_CRC_OFF,
		   rp_crc16(p, RP_LEN_CONFIG));
	p[RP_CONFIG_DATA_SOURCE_OFF] = m->cfg.source;
	send(m, RP_T_CONFIG_DATA, seq);
}

static void send_version(master_t *m, uint8_t seq)
{
	uint8_t *p = m->tx + RP_OFF_PAYLOAD;

	p[RP_VERSION_INFO_PROTOCOL_OFF] = RP_PROTOCOL_VERSION;
	p[RP_VERSION_INFO_FW_MAJOR_OFF] = FW_VERSION_MAJOR;
	p[RP_VERSION_INFO_FW_MINOR_OFF] = FW_VERSION_MINOR;
	p[RP_VERSION_INFO_FW_PATCH_OFF] = FW_VERSION_PATCH;
	rp_put_u16(p + RP_VERSION_INFO_SCHEMA_CRC_OFF, RP_SCHEMA_CRC);
	send(m, RP_T_VERSION_INFO, seq);
}

/* An order that commands the servos (SET_REFS, HOLD, RELAX) re-arms the
 * command watchdog, and arms it the first time. Requests (STATE_REQUEST,
 * CONFIG_READ, VERSION, PING) and CONFIG do not: a host that still polls
 * but no longer commands (its controller died) must see the watchdog
 * trip. */
static void servo_order(master_t *m)
{
	m->last_order_ms = hal_millis();
	m->wdg = 0;
	m->wdg_armed = 1;
}

static void on_set_refs(master_t *m, const uint8_t *p, uint8_t seq)
{
	uint8_t i;

	/* Check everything before changing anything: a bad order is refused
	 * whole, so no part of it reaches a servo. */
	for (i = 0; i < RP_NUM_LEGS; i++)
		if (p[RP_SET_REFS_MODES_OFF + i] > RP_REFLEX_MODE_MAX) {
			nak(m, RP_T_SET_REFS, seq, RP_NAK_CODE_BAD_VALUE);
			return;
		}
	for (i = 0; i < RP_NUM_SERVOS; i++)
		m->raw_ref[i] = rp_get_u16(p + RP_SET_REFS_PULSES_US_OFF +
					   2 * i);
	for (i = 0; i < RP_NUM_LEGS; i++)
		m->mode[i] = p[RP_SET_REFS_MODES_OFF + i];
	m->have_refs = 1;
	m->hold = 0;
	m->relaxed = 0;
	m->refs_seq = seq;
	apply_refs(m);
	servo_order(m);
	master_spi_cycle(m);
}

static void on_config(master_t *m, const uint8_t *p, uint8_t seq)
{
	mcfg_t c = m->cfg;

	if (m->ee_active) {
		nak(m, RP_T_CONFIG, seq, RP_NAK_CODE_BUSY);
		return;
	}
	if (!mcfg_from_payload(&c, p)) {
		nak(m, RP_T_CONFIG, seq, RP_NAK_CODE_BAD_VALUE);
		return;
	}
	c.source = RP_CONFIG_SOURCE_HOST;
	m->cfg = c;
	/* New limits hold for the references already out, from the next
	 * SPI cycle on. */
	apply_refs(m);
	mcfg_ee_image(&m->cfg, m->ee_img);
	m->ee_pos = 0;
	m->ee_active = 1;
	ack(m, RP_T_CONFIG, seq);
}

void master_on_frame(master_t *m, const uint8_t *f)
{
	uint8_t type = f[RP_OFF_TYPE], seq = f[RP_OFF_SEQ];
	const uint8_t *p = f + RP_OFF_PAYLOAD;

	switch (type) {
	case RP_T_SET_REFS:
		on_set_refs(m, p, seq);
		break;
	case RP_T_STATE_REQUEST:
		/* Exchange with the legs first: the answer then reflects
		 * the orders before it (0.7 ms, far less than the 4.8 ms
		 * the reply takes on the wire). Not an order to the servos:
		 * the command watchdog is not re-armed. */
		master_spi_cycle(m);
		send_measurement(m, seq);
		break;
	case RP_T_HOLD:
		m->hold = 1;
		servo_order(m);
		ack(m, type, seq);
		master_spi_cycle(m);
		break;
	case RP_T_RELAX:
		m->relaxed = 1;
		servo_order(m);
		ack(m, type, seq);
		master_spi_cycle(m);
		break;
	case RP_T_CONFIG:
		on_config(m, p, seq);
		break;
	case RP_T_CONFIG_READ:
		send_config(m, seq);
		break;
	case RP_T_VERSION:
		send_version(m, seq);
		break;
	case RP_T_PING:
		memcpy(m->tx + RP_OFF_PAYLOAD + RP_PONG_TOKEN_OFF,
		       p + RP_PING_TOKEN_OFF, 4);
		send(m, RP_T_PONG, seq);
		break;
	default:
		/* A declared master-to-host frame (an echo, a crossed line). */
		nak(m, type, seq, RP_NAK_CODE_NOT_AN_ORDER);
		break;
	}
}

/* The per-leg steps of the SPI cycle are kept out of line on purpose: when
 * inlined, gcc hoists their address arithmetic to the top of the leg loop,
 * between two transfers, instead of leaving it in the slave's gaps. */
#define GAP_WORK __attribute__((noinline))

/* Packs the transfer for one leg from the clamped references (CRC left to
 * ll_seal). */
static GAP_WORK void fill(const master_t *m, uint8_t leg, uint8_t out[LL_SIZE])
{
	ll_cmd_t c;
	uint8_t k;

	c.mode = m->mode[leg];
	c.hold = m->hold || m->wdg;
	c.relax = m->relaxed || !m->have_refs;
	for (k = 0; k < 3; k++)
		c.ref[k] = m->out_ref[3 * leg + k];
	ll_fill_cmd(&c, out);
}

/* Notes whether leg's reply is good; returns 1 when its fields may be
 * read (the kept readings are otherwise the last good ones). */
static GAP_WORK uint8_t check(master_t *m, uint8_t leg,
			       const uint8_t in[LL_SIZE])
{
	uint8_t bit = (uint8_t)(1u << leg);
	uint8_t ok = ll_check_reply(in);

	/* A bad reply, or the leg saying it dropped our last transfer:
	 * either way that link is faulty right now. */
	if (!ok || (in[0] & LL_ST_RX_ERROR)) {
		m->leg_faults |= bit;
		if (!m->booting)	/* not a fault: the leg is starting */
			m->errors |= RP_ERRORS_LEG_LINK;
	} else {
		m->leg_faults &= (uint8_t)~bit;
	}
	return ok;
}

static GAP_WORK void absorb_pots(master_t *m, uint8_t leg,
				 const uint8_t in[LL_SIZE])
{
	ll_reply_t r;
	uint16_t *pot = &m->pot[3 * leg];

	ll_read_reply(in, &r);
	pot[0] = r.pot[0];
	pot[1] = r.pot[1];
	pot[2] = r.pot[2];
}

static GAP_WORK void absorb_flags(master_t *m, uint8_t leg,
				  const uint8_t in[LL_SIZE])
{
	uint8_t bit = (uint8_t)(1u << leg);

	if (in[0] & LL_ST_FOOT)
		m->foot |= bit;
	else
		m->foot &= (uint8_t)~bit;
	if (in[0] & LL_ST_BLOCKED)
		m->blocked |= bit;
	else
		m->blocked &= (uint8_t)~bit;
}

void master_spi_cycle(master_t *m)
{
	uint8_t out[2][LL_SIZE];
	uint8_t in[2][LL_SIZE];
	uint8_t leg, k, ok = 0;

	/*
	 * The slave needs LL_GAP_US between bytes (hal_spi_xfer waits for
	 * it); the work of the cycle is cut into pieces shorter than that
	 * gap and done inside it: packing the next leg, sealing it, checking
	 * and reading the previous reply. The transfers then run back to
	 * back at the bus's own pace.
	 */
	fill(m, 0, out[0]);
	ll_seal(out[0]);
	for (leg = 0; leg < RP_NUM_LEGS; leg++) {
		uint8_t *o = out[leg & 1], *i = in[leg & 1];
		uint8_t *next = out[(leg + 1) & 1];
		const uint8_t *prev = in[(leg + 1) & 1];

		i[0] = hal_spi_first(leg, o[0]);
		for (k = 0; k < LL_SIZE; k++) {
			if (k)
				i[k] = hal_spi_xfer(o[k]);
			if (k == 0 && leg + 1 < RP_NUM_LEGS)
				fill(m, (uint8_t)(leg + 1), next);
			else if (k == 1 && leg + 1 < RP_NUM_LEGS)
				ll_seal(next);
			else if (k == 2 && leg > 0)
				ok = check(m, (uint8_t)(leg - 1), prev);
			else if (k == 3 && leg > 0 && ok)
				absorb_pots(m, (uint8_t)(leg - 1), prev);
			else if (k == 4 && leg > 0 && ok)
				absorb_flags(m, (uint8_t)(leg - 1), prev);
		}
		hal_leg_deselect();
	}
	leg = RP_NUM_LEGS - 1;
	if (check(m, leg, in[leg & 1])) {
		absorb_pots(m, leg, in[leg & 1]);
		absorb_flags(m, leg, in[leg & 1]);
	}
	m->last_cycle_ms = hal_millis();
}

static void poll_adc(master_t *m)
{
	uint16_t v;

	if (hal_adc_busy())
		return;
	if (m->adc_run) {
		v = hal_adc_value() & 0x3FFu;
		if (m->adc_ch == 0)
			m->accel_x = v;
		else if (m->adc_ch == 1)
			m->accel_y = v;
		else
			m->gyro = v;
	}
	m->adc_ch = (uint8_t)(m->adc_ch == 2 ? 0 : m->adc_ch + 1);
	hal_adc_start(m->adc_ch);
	m->adc_run = 1;
}

/* One EEPROM byte per pass (a write takes ~8.5 ms): the link keeps being
 * served while a configuration is stored. Then the copy is verified. */
static void poll_eeprom(master_t *m)
{
	uint16_t a;
	uint8_t i;

	if (!m->ee_active || hal_eeprom_busy())
		return;
	if (m->ee_pos < MCFG_EE_SIZE) {
		a = (uint16_t)(MCFG_EE_ADDR + m->ee_pos);
		if (hal_eeprom_read(a) != m->ee_img[m->ee_pos])
			hal_eeprom_write(a, m->ee_img[m->ee_pos]);
		m->ee_pos++;
		return;
	}
	for (i = 0; i < MCFG_EE_SIZE; i++)
		if (hal_eeprom_read((uint16_t)(MCFG_EE_ADDR + i)) !=
		    m->ee_img[i]) {
			m->errors |= RP_ERRORS_EEPROM;
			break;
		}
	m->ee_active = 0;
}

void master_poll(master_t *m)
{
	const uint8_t *f;
	uint32_t bad;
	uint16_t now;
	uint8_t k;
	int16_t c;

	hal_wdt_kick();
	m->errors |= hal_uart_take_errors();
	for (k = 0; k < MASTER_RX_BURST; k++) {
		c = hal_uart_getc();
		if (c < 0)
			break;
		rp_parser_push(&m->parser, (uint8_t)c);
		while ((f = rp_parser_next(&m->parser)) != 0)
			master_on_frame(m, f);
	}
	bad = m->parser.crc_errors + m->parser.length_errors +
		m->parser.type_errors;
	if (bad != m->bad_seen) {
		m->bad_seen = bad;
		m->errors |= RP_ERRORS_BAD_FRAME;
	}
	/* Read the clock after the orders: one handled in this pass has
	 * just re-armed the watchdog. Before the first servo order the legs
	 * are relaxed (no pulses): nothing to guard yet. */
	now = hal_millis();
	if (m->booting && (uint16_t)(now - m->boot_ms) >= MASTER_BOOT_MS)
		m->booting = 0;
	if (m->wdg_armed && !m->wdg &&
	    (uint16_t)(now - m->last_order_ms) >= m->cfg.watchdog_ms) {
		m->wdg = 1;
		m->errors |= RP_ERRORS_WATCHDOG_TRIPPED;
		master_spi_cycle(m);
	}
	if ((uint16_t)(now - m->last_cycle_ms) >= MASTER_CYCLE_MS)
		master_spi_cycle(m);
	poll_adc(m);
	poll_eeprom(m);
}
