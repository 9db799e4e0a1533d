/* Cores and wires: SPI by chip select, servo pins, ADC, switches, traps. */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include <avr_adc.h>
#include <avr_extint.h>
#include <avr_ioport.h>
#include <avr_spi.h>
#include <avr_timer.h>
#include <avr_uart.h>
#include <sim_cycle_timers.h>
#include <sim_elf.h>

#include "hil.h"

/* A pulse "changed" when it differs from the previous one by more than this
 * (us): twice the HS-645MG deadband, above the jitter an SPI interrupt adds
 * to the servo interrupt's edges (docs/firmware.md). */
#define CHANGE_US 16.0
/* A servo channel silent for this long (three 20 ms frames) has no pulse. */
#define SILENT_NS 60000000ll
/* What the master reads on MISO when no leg drives it (pulled up). */
#define MISO_IDLE 0xFF
#define SPI_BITS 8		/* SCK periods a byte */
#define EXT_INTS 2		/* INT0, INT1 */
#define WGM_FAST_PWM_ICR 14	/* timer mode: fast PWM, TOP = ICR1 */

/* Trap 2: the default sleep throttles to wall time; the harness paces. */
static void no_sleep(avr_t *avr, avr_cycle_count_t how_long)
{
	(void)avr;
	(void)how_long;
}

/* Trap 3: timer mode 14 (fast PWM, TOP = ICR1) is mapped to the wrong kind
 * in simavr 1.6, so OCR writes never take effect. Patch every 16-bit timer
 * whose mode 14 entry says "phase correct PWM, TOP = ICR". */
static void patch_timer_mode14(avr_t *avr)
{
	for (avr_io_t *io = avr->io_port; io; io = io->next) {
		avr_timer_t *t;

		if (!io->kind || strcmp(io->kind, "timer"))
			continue;
		t = (avr_timer_t *)io;
		if (t->wgm_op[WGM_FAST_PWM_ICR].kind == avr_timer_wgm_pwm &&
		    t->wgm_op[WGM_FAST_PWM_ICR].top == avr_timer_wgm_reg_icr)
			t->wgm_op[WGM_FAST_PWM_ICR].kind =
				avr_timer_wgm_fast_pwm;
	}
}

int wire_core(hil_core_t *c, const char *elf, const char *mcu,
	      uint32_t hz, uint32_t vcc_mv)
{
	elf_firmware_t fw;
	uint32_t flags;
	avr_t *avr;

	memset(&fw, 0, sizeof(fw));
	if (elf_read_firmware(elf, &fw)) {
		fprintf(stderr, "hil: %s: cannot read %s\n", c->name, elf);
		return -1;
	}
	if (!fw.mmcu[0]) {
		fprintf(stderr, "hil: %s: %s has no .mmcu section, "
			"assuming %s\n", c->name, elf, mcu);
		snprintf(fw.mmcu, sizeof(fw.mmcu), "%s", mcu);
	}
	if (!fw.frequency)
		fw.frequency = hz;
	avr = avr_make_mcu_by_name(fw.mmcu);
	if (!avr) {
		fprintf(stderr, "hil: %s: unknown MCU %s\n", c->name, fw.mmcu);
		return -1;
	}
	avr_init(avr);
	avr_load_firmware(avr, &fw);
	/* Trap 8: without declared supplies the ADC reference is 3.3 V. */
	if (!avr->vcc || !avr->avcc || !avr->aref) {
		fprintf(stderr, "hil: %s: %s declares no supply voltages in "
			".mmcu, using %u mV\n", c->name, elf, vcc_mv);
		if (!avr->vcc)
			avr->vcc = vcc_mv;
		if (!avr->avcc)
			avr->avcc = vcc_mv;
		if (!avr->aref)
			avr->aref = vcc_mv;
	}
	avr->sleep = no_sleep;
	/* Trap 1: each empty poll of a UART status register sleeps 1 us. */
	for (char u = '0'; u < '0' + HIL_UARTS; u++) {
		if (avr_ioctl(avr, AVR_IOCTL_UART_GET_FLAGS(u), &flags))
			continue;
		flags &= ~(uint32_t)(AVR_UART_FLAG_POLL_SLEEP |
				     AVR_UART_FLAG_STDIO);
		avr_ioctl(avr, AVR_IOCTL_UART_SET_FLAGS(u), &flags);
	}
	/* Trap 4: INTn held low at the reset sense bits is polled every
	 * cycle. */
	for (uint8_t n = 0; n < EXT_INTS; n++)
		avr_extint_set_strict_lvl_trig(avr, n, 0);
	patch_timer_mode14(avr);
	c->avr = avr;
	return 0;
}

/* Trap 5: a pin raised from outside stays only if declared external. */
void drive_pin(hil_core_t *c, hil_pin_t p, uint8_t level)
{
	int k = p.port - 'A';
	uint8_t bit = (uint8_t)(1u << p.pin);
	avr_ioport_external_t e;

	if (!p.port)
		return;
	c->drive.mask[k] |= bit;
	if (level)
		c->drive.value[k] |= bit;
	else
		c->drive.value[k] &= (uint8_t)~bit;
	e.name = (unsigned)p.port;
	e.mask = c->drive.mask[k];
	e.value = c->drive.value[k];
	avr_ioctl(c->avr, AVR_IOCTL_IOPORT_SET_EXTERNAL(p.port), &e);
	avr_raise_irq(avr_io_getirq(c->avr, AVR_IOCTL_IOPORT_GETIRQ(p.port),
				    p.pin), level ? 1 : 0);
}

/* ---- ADC: values supplied just in time, on the conversion trigger ---- */

static void adc_trigger(avr_irq_t *irq, uint32_t value, void *param)
{
	hil_core_t *c = param;
	avr_irq_t *in = irq - ADC_IRQ_OUT_TRIGGER;
	union {
		avr_adc_mux_t mux;
		uint32_t v;
	} e = { .v = value };

	if (e.mux.kind == ADC_MUX_SINGLE && e.mux.src < HIL_ADC_CHANNELS)
		avr_raise_irq(in + e.mux.src, c->adc_mv[e.mux.src]);
	if (e.mux.kind == ADC_MUX_DIFF && e.mux.src < HIL_ADC_CHANNELS &&
	    e.mux.diff < HIL_ADC_CHANNELS) {
		avr_raise_irq(in + e.mux.src, c->adc_mv[e.mux.src]);
		avr_raise_irq(in + e.mux.diff, c->adc_mv[e.mux.diff]);
	}
}

static void wire_adc(hil_core_t *c)
{
	avr_irq_t *t = avr_io_getirq(c->avr, AVR_IOCTL_ADC_GETIRQ,
				     ADC_IRQ_OUT_TRIGGER);

	if (t)
		avr_irq_register_notify(t, adc_trigger, c);
}

/* ---- SPI: the master's bytes go to the leg its chip select picks ---- */

static void leg_spi_out(avr_irq_t *irq, uint32_t value, void *param)
{
	hil_core_t *c = param;

	(void)irq;
	c->spi_reply = (uint8_t)value;
	c->spi_replied = 1;
}

static void master_spi_out(avr_irq_t *irq, uint32_t value, void *param)
{
	hil_sim_t *s = param;
	uint8_t reply = MISO_IDLE;
	int sel = s->selected;

	(void)irq;
	s->spi_bytes++;
	if (sel >= 0 && sel < s->nlegs && !(s->dead_legs & (1u << sel))) {
		hil_core_t *l = &s->leg[sel];

		l->spi_replied = 0;
		avr_raise_irq(s->leg_spi_in[sel], value & 0xFF);
		if (l->spi_replied)
			reply = l->spi_reply;
	} else {
		s->spi_unrouted++;
	}
	avr_raise_irq(s->master_spi_in, reply);
}

static void cs_change(avr_irq_t *irq, uint32_t value, void *param)
{
	hil_core_t *leg = param;
	hil_sim_t *s = leg->sim;
	int n = 0;

	(void)irq;
	s->cs_level[leg->index] = value & 1;
	s->selected = -1;
	for (int i = 0; i < s->nlegs; i++)
		if (!s->cs_level[i] && n++ == 0)
			s->selected = i;
	if (n > 1)
		s->spi_contention++;
	drive_pin(leg, s->board.ss, value & 1);
}

/*
 * simavr 1.6 shifts every SPI byte in a fixed 100 us, whatever SPR/SPI2X
 * say (trap 6): six 6-byte leg transfers take 4 ms instead of the 0.65 ms
 * of the real 1 MHz clock. With `real` timing a second SPDR write hook
 * (simavr chains shared IO writers) moves simavr's own end-of-byte timer
 * to 8 SCK periods after the write.
 */
static avr_spi_t *find_spi(avr_t *avr)
{
	for (avr_io_t *io = avr->io_port; io; io = io->next)
		if (io->kind && !strcmp(io->kind, "spi"))
			return (avr_spi_t *)io;
	return NULL;
}

static void spdr_write_retime(avr_t *avr, avr_io_addr_t addr, uint8_t v,
			      void *param)
{
	static const uint8_t div_shift[4] = { 2, 4, 6, 7 };	/* 4..128 */
	avr_spi_t *spi = param;
	avr_cycle_timer_slot_p t;
	uint8_t spr, x2;
	avr_cycle_count_t bit;

	(void)addr;
	(void)v;
	if (!avr_regbit_get(avr, spi->spe) || !avr_regbit_get(avr, spi->mstr))
		return;
	spr = (uint8_t)(avr_regbit_get(avr, spi->spr[0]) |
			(avr_regbit_get(avr, spi->spr[1]) << 1));
	x2 = avr_regbit_get(avr, spi->spr[2]);
	bit = ((avr_cycle_count_t)1 << div_shift[spr]) >> x2;
	for (t = avr->cycle_timers.timer; t; t = t->next)
		if (t->param == spi)
			break;
	if (!t)
		return;
	{
		avr_cycle_timer_t fn = t->timer;

		avr_cycle_timer_cancel(avr, fn, spi);
		avr_cycle_timer_register(avr, SPI_BITS * bit, fn, spi);
	}
}

void wire_spi(hil_sim_t *s, int real_clock)
{
	avr_irq_t *out;
	avr_spi_t *spi = find_spi(s->master.avr);

	if (real_clock && spi)
		avr_register_io_write(s->master.avr, spi->r_spdr,
				      spdr_write_retime, spi);

	s->selected = -1;
	s->master_spi_in = avr_io_getirq(s->master.avr,
					 AVR_IOCTL_SPI_GETIRQ(0),
					 SPI_IRQ_INPUT);
	out = avr_io_getirq(s->master.avr, AVR_IOCTL_SPI_GETIRQ(0),
			    SPI_IRQ_OUTPUT);
	avr_irq_register_notify(out, master_spi_out, s);
	for (int i = 0; i < s->nlegs; i++) {
		hil_core_t *l = &s->leg[i];
		hil_pin_t cs = s->board.cs[s->cs_of[i]];

		s->cs_level[i] = 1;
		s->leg_spi_in[i] = avr_io_getirq(l->avr,
						 AVR_IOCTL_SPI_GETIRQ(0),
						 SPI_IRQ_INPUT);
		avr_irq_register_notify(avr_io_getirq(l->avr,
			AVR_IOCTL_SPI_GETIRQ(0), SPI_IRQ_OUTPUT),
			leg_spi_out, l);
		drive_pin(l, s->board.ss, 1);
		if (!cs.port)
			continue;
		avr_irq_register_notify(avr_io_getirq(s->master.avr,
			AVR_IOCTL_IOPORT_GETIRQ(cs.port), cs.pin),
			cs_change, l);
	}
}

/* ---- servo pulses measured from pin changes, with cycle counts ---- */

typedef struct {
	hil_core_t *core;
	int joint;
} pwm_ref_t;

static pwm_ref_t pwm_refs[RP_NUM_LEGS][RP_JOINTS_PER_LEG];

static void servo_edge(avr_irq_t *irq, uint32_t value, void *param)
{
	pwm_ref_t *r = param;
	hil_core_t *c = r->core;
	hil_pwm_t *p = &c->pwm[r->joint];
	avr_cycle_count_t now = c->avr->cycle;
	uint8_t level = value & 1;

	(void)irq;
	if (level == p->level)
		return;
	p->level = level;
	if (level) {
		p->rise = now;
		return;
	}
	if (!p->rise)
		return;
	{
		double w = (double)(now - p->rise) * 1e6 / c->avr->frequency;
		int64_t end = hil_ns(c, now);
		int silent = !p->pulses ||
			     end - hil_ns(c, p->fall) > SILENT_NS;

		if (silent || fabs(w - p->width_us) > CHANGE_US)
			p->changed_ns = end;
		p->width_us = w;
		p->fall = now;
		p->pulses++;
	}
}

void wire_legs(hil_sim_t *s)
{
	const hil_board_t *b = &s->board;

	for (int i = 0; i < s->nlegs; i++) {
		hil_core_t *l = &s->leg[i];

		wire_adc(l);
		for (int j = 0; j < RP_JOINTS_PER_LEG; j++) {
			hil_pin_t p = b->servo[j];

			l->pwm[j].changed_ns = -1;
			if (!p.port)
				continue;
			pwm_refs[i][j].core = l;
			pwm_refs[i][j].joint = j;
			avr_irq_register_notify(avr_io_getirq(l->avr,
				AVR_IOCTL_IOPORT_GETIRQ(p.port), p.pin),
				servo_edge, &pwm_refs[i][j]);
		}
		for (int k = 0; k < HIL_MAX_IDPINS; k++)
			drive_pin(l, b->id[k], (uint8_t)((i >> k) & 1));
		set_foot(s, i, 0);
	}
}

void wire_body(hil_sim_t *s)
{
	wire_adc(&s->master);
}

void set_foot(hil_sim_t *s, int leg, int closed)
{
	const hil_board_t *b = &s->board;
	uint8_t level = closed ? b->foot_closed_level : !b->foot_closed_level;

	if (closed)
		s->foot_closed |= (uint8_t)(1u << leg);
	else
		s->foot_closed &= (uint8_t)~(1u << leg);
	drive_pin(&s->leg[leg], b->foot, level);
}

double pwm_width(const hil_sim_t *s, int servo, int64_t stale_ns)
{
	const hil_core_t *l = &s->leg[servo / RP_JOINTS_PER_LEG];
	const hil_pwm_t *p = &l->pwm[servo % RP_JOINTS_PER_LEG];

	if (servo / RP_JOINTS_PER_LEG >= s->nlegs || !p->pulses)
		return 0.0;
	if (s->now_ns - hil_ns(l, p->fall) > stale_ns)
		return 0.0;
	return p->width_us;
}
