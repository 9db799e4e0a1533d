/* Single-producer single-consumer byte ring shared by an ISR and main loop. */
#ifndef RING_H
#define RING_H

#include <stdint.h>

/*
 * 256 bytes with 8-bit indices: the index wrap is free and each index is
 * written by one side only, in one (atomic) byte store, so no lock is
 * needed between the UART interrupt and the main loop. Holds 255 bytes.
 */
typedef struct {
	volatile uint8_t head;	/* written by the producer */
	volatile uint8_t tail;	/* written by the consumer */
	uint8_t buf[256];
} ring_t;

static inline void ring_init(ring_t *r)
{
	r->head = 0;
	r->tail = 0;
}

static inline uint8_t ring_count(const ring_t *r)
{
	return (uint8_t)(r->head - r->tail);
}

static inline uint8_t ring_free(const ring_t *r)
{
	return (uint8_t)(255u - ring_count(r));
}

/* Returns 0 when full (the byte is lost; the caller flags the overflow). */
static inline uint8_t ring_put(ring_t *r, uint8_t b)
{
	uint8_t h = r->head;

	if ((uint8_t)(h + 1) == r->tail)
		return 0;
	r->buf[h] = b;
	r->head = (uint8_t)(h + 1);
	return 1;
}

/* Returns -1 when empty. */
static inline int16_t ring_get(ring_t *r)
{
	uint8_t t = r->tail;
	uint8_t b;

	if (t == r->head)
		return -1;
	b = r->buf[t];
	r->tail = (uint8_t)(t + 1);
	return b;
}

#endif
