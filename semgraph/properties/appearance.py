"""Appearance property: image descriptors, a torch classifier, and an LSTM temporal scene model.

Descriptors (opencv + numpy, vectorised over pixels)
-----------------------------------------------------
* :func:`colour_histogram` -- global HSV histogram: a joint hue x saturation histogram plus a value
  histogram, each L1-normalised.
* :func:`gradient_histograms` -- in the spirit of Composed Receptive Field Histograms (CRFH, Linde &
  Lindeberg; used for place appearance by Pronobis et al.): at each scale ``sigma`` the image is
  Gaussian-smoothed, first derivatives give gradient orientation and magnitude, and a joint
  orientation x magnitude histogram (magnitude weighted, magnitude bins log-spaced) is taken; one
  block per scale.
* :class:`ORBVocabulary` -- bag of visual words: ORB binary descriptors unpacked to bits, quantised by a
  k-means vocabulary (``sklearn.cluster.MiniBatchKMeans``; squared Euclidean distance on bits is the
  Hamming distance), an L1-normalised word histogram per image.
* :class:`AppearanceDescriptor` concatenates the three blocks.

Images are ``(H, W, 3)`` BGR (opencv order) or ``(H, W)`` grey ``uint8`` arrays, at least 16 x 16.

Models (torch, imported lazily inside methods)
----------------------------------------------
* :class:`AppearanceClassifier` -- registered as property ``"appearance"``: a small MLP (one hidden
  ReLU layer, softmax output) on standardised descriptors, trained with Adam on cross-entropy.  The
  trained weights are kept as numpy arrays, so prediction and pickling need no torch.
* :class:`TemporalSceneModel` -- an LSTM over per-frame feature vectors (e.g. descriptors or the
  per-frame class probabilities of a frame classifier) followed by a linear softmax layer, as the
  Inception-v3 + LSTM scene classifier of the camera-and-laser paper; causal (uses frames up to
  ``t`` for the output at ``t``), so it can run online.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from sklearn.base import TransformerMixin
from sklearn.utils import check_array

from semgraph.properties.base import (
    PropertyModel,
    PropertyModelError,
    register_property_model,
)

__all__ = [
    "AppearanceClassifier",
    "AppearanceDescriptor",
    "AppearanceError",
    "ORBVocabulary",
    "TemporalSceneModel",
    "check_image",
    "colour_histogram",
    "gradient_histograms",
]

MIN_IMAGE_SIDE = 16


class AppearanceError(PropertyModelError):
    """Bad input to the appearance descriptors or models (empty image, wrong dtype, ...)."""


def check_image(image, where: str = "image") -> np.ndarray:
    """Validate an image and return it as ``(H, W, 3)`` ``uint8`` BGR.

    Raises :class:`AppearanceError` naming ``where`` for: not an array, empty, fewer than 16 pixels per
    side, wrong number of dimensions / channels, or a dtype other than ``uint8``.
    """
    if image is None:
        raise AppearanceError(f"{where}: image is None")
    img = np.asarray(image)
    if img.size == 0:
        raise AppearanceError(f"{where}: image is empty (shape {img.shape})")
    if img.dtype != np.uint8:
        raise AppearanceError(
            f"{where}: image dtype is {img.dtype}, expected uint8 (0-255); convert e.g. with "
            "(img * 255).clip(0, 255).astype(np.uint8)"
        )
    if img.ndim == 3 and img.shape[2] == 1:
        img = img[:, :, 0]
    if img.ndim == 2:
        img = np.repeat(img[:, :, None], 3, axis=2)
    if img.ndim != 3 or img.shape[2] not in (3, 4):
        raise AppearanceError(f"{where}: expected (H, W), (H, W, 3) or (H, W, 4) image, got shape {img.shape}")
    if img.shape[2] == 4:
        img = img[:, :, :3]
    if min(img.shape[:2]) < MIN_IMAGE_SIDE:
        raise AppearanceError(f"{where}: image {img.shape[1]}x{img.shape[0]} is smaller than {MIN_IMAGE_SIDE}x{MIN_IMAGE_SIDE}")
    return np.ascontiguousarray(img)


def _check_images(images, where: str = "X") -> list[np.ndarray]:
    if isinstance(images, np.ndarray) and (images.ndim == 2 or (images.ndim == 3 and images.shape[2] in (1, 3, 4))):
        # a single image passed where a sequence was expected (grey stacks have width >= 16)
        raise AppearanceError(f"{where}: expected a sequence of images, got one image of shape {images.shape}; pass [image]")
    try:
        seq = list(images)
    except TypeError as exc:
        raise AppearanceError(f"{where}: expected a sequence of images, got {type(images).__name__}") from exc
    if not seq:
        raise AppearanceError(f"{where}: no images given")
    return [check_image(im, f"{where}[{i}]") for i, im in enumerate(seq)]


# ================================================================================== descriptors
def colour_histogram(image, h_bins: int = 8, s_bins: int = 4, v_bins: int = 4) -> np.ndarray:
    """Global HSV colour histogram ``(h_bins * s_bins + v_bins,)``: joint H x S block then V block,
    each summing to 1 (opencv hue range 0-179)."""
    import cv2

    img = check_image(image)
    hsv = cv2.cvtColor(img, cv2.COLOR_BGR2HSV)
    hs = cv2.calcHist([hsv], [0, 1], None, [h_bins, s_bins], [0, 180, 0, 256]).ravel()
    v = cv2.calcHist([hsv], [2], None, [v_bins], [0, 256]).ravel()
    hs, v = hs.astype(np.float64), v.astype(np.float64)
    return np.concatenate([hs / max(hs.sum(), 1.0), v / max(v.sum(), 1.0)])


def gradient_histograms(
    image,
    sigmas: Sequence[float] = (1.0, 2.0, 4.0),
    orientation_bins: int = 8,
    magnitude_bins: int = 4,
    max_magnitude: float = 64.0,
) -> np.ndarray:
    """CRFH-like multi-scale joint histograms of gradient orientation x magnitude.

    For each ``sigma`` (pixels): grey image (0-255) smoothed with a Gaussian, derivatives by Sobel,
    orientation in ``[0, 2 pi)`` in ``orientation_bins`` bins, magnitude in ``magnitude_bins``
    log-spaced bins up to ``max_magnitude`` (grey levels per pixel; larger magnitudes go in the last
    bin); entries weighted by magnitude and normalised to sum 1 per scale (a flat image gives zeros).
    Returns ``(len(sigmas) * orientation_bins * magnitude_bins,)``.
    """
    import cv2

    img = check_image(image)
    grey = cv2.cvtColor(img, cv2.COLOR_BGR2GRAY).astype(np.float32)
    edges = np.geomspace(0.5, max_magnitude, magnitude_bins + 1)[1:-1]
    blocks = []
    for s in sigmas:
        if not s > 0:
            raise AppearanceError(f"gradient scale sigma must be > 0, got {s!r}")
        sm = cv2.GaussianBlur(grey, (0, 0), float(s))
        gx = cv2.Sobel(sm, cv2.CV_32F, 1, 0, ksize=3) / 8.0
        gy = cv2.Sobel(sm, cv2.CV_32F, 0, 1, ksize=3) / 8.0
        mag = np.hypot(gx, gy).ravel()
        ang = np.mod(np.arctan2(gy, gx).ravel(), 2 * np.pi)
        ob = np.minimum((ang / (2 * np.pi) * orientation_bins).astype(np.int64), orientation_bins - 1)
        mb = np.searchsorted(edges, mag)
        h = np.bincount(ob * magnitude_bins + mb, weights=mag, minlength=orientation_bins * magnitude_bins)
        total = h.sum()
        blocks.append(h / total if total > 0 else h)
    return np.concatenate(blocks)


def orb_descriptors(image, n_features: int = 300) -> np.ndarray:
    """ORB descriptors of an image as a ``(n, 256)`` float32 0/1 bit array (``(0, 256)`` when none)."""
    import cv2

    img = check_image(image)
    grey = cv2.cvtColor(img, cv2.COLOR_BGR2GRAY)
    side = min(grey.shape)
    patch = int(max(7, min(31, side // 4)))
    orb = cv2.ORB_create(nfeatures=int(n_features), edgeThreshold=patch, patchSize=patch, fastThreshold=10)
    _, desc = orb.detectAndCompute(grey, None)
    if desc is None or len(desc) == 0:
        return np.zeros((0, 256), dtype=np.float32)
    return np.unpackbits(desc, axis=1).astype(np.float32)


@dataclass
class ORBVocabulary:
    """Bag-of-visual-words on ORB features with a k-means vocabulary.

    Args:
        n_words: vocabulary size; n_features: ORB features per image; seed: k-means seed.
    """

    n_words: int = 32
    n_features: int = 300
    seed: int = 0
    centres: np.ndarray | None = field(default=None, repr=False)

    def fit(self, images) -> ORBVocabulary:
        from sklearn.cluster import MiniBatchKMeans

        imgs = _check_images(images, "images")
        desc = [orb_descriptors(im, self.n_features) for im in imgs]
        alld = np.concatenate(desc) if desc else np.zeros((0, 256), np.float32)
        if alld.shape[0] < self.n_words:
            raise AppearanceError(
                f"only {alld.shape[0]} ORB features in {len(imgs)} training images, fewer than n_words={self.n_words}: "
                "use larger / more textured images or a smaller vocabulary"
            )
        km = MiniBatchKMeans(n_clusters=self.n_words, random_state=self.seed, n_init=3, batch_size=1024)
        km.fit(alld)
        self.centres = km.cluster_centers_.astype(np.float32)
        return self

    def transform(self, images) -> np.ndarray:
        """``(n_images, n_words)`` L1-normalised word histograms (zeros for an image without features)."""
        if self.centres is None:
            raise AppearanceError("ORBVocabulary is not fitted: call fit(images) first")
        imgs = _check_images(images, "images")
        out = np.zeros((len(imgs), self.n_words))
        c2 = np.sum(self.centres**2, axis=1)
        for i, im in enumerate(imgs):
            d = orb_descriptors(im, self.n_features)
            if len(d) == 0:
                continue
            dist = c2[None, :] - 2.0 * d @ self.centres.T  # + |d|^2, constant per row
            words = np.argmin(dist, axis=1)
            h = np.bincount(words, minlength=self.n_words)
            out[i] = h / h.sum()
        return out


@dataclass
class AppearanceDescriptor:
    """Concatenated global colour histogram, CRFH-like gradient histograms and ORB bag of words.

    ``n_words = 0`` disables the bag-of-words block (then :meth:`fit` is not required).
    """

    h_bins: int = 8
    s_bins: int = 4
    v_bins: int = 4
    sigmas: tuple[float, ...] = (1.0, 2.0, 4.0)
    orientation_bins: int = 8
    magnitude_bins: int = 4
    n_words: int = 32
    seed: int = 0
    vocabulary: ORBVocabulary | None = field(default=None, repr=False)

    @property
    def dimension(self) -> int:
        return (
            self.h_bins * self.s_bins
            + self.v_bins
            + len(self.sigmas) * self.orientation_bins * self.magnitude_bins
            + self.n_words
        )

    def fit(self, images) -> AppearanceDescriptor:
        if self.n_words > 0:
            self.vocabulary = ORBVocabulary(self.n_words, seed=self.seed).fit(images)
        return self

    def transform(self, images) -> np.ndarray:
        """``(n_images, dimension)`` descriptors."""
        imgs = _check_images(images, "X")
        glob = np.array(
            [
                np.concatenate(
                    [
                        colour_histogram(im, self.h_bins, self.s_bins, self.v_bins),
                        gradient_histograms(im, self.sigmas, self.orientation_bins, self.magnitude_bins),
                    ]
                )
                for im in imgs
            ]
        )
        if self.n_words == 0:
            return glob
        if self.vocabulary is None:
            raise AppearanceError("AppearanceDescriptor is not fitted (needed for the bag of words): call fit(images)")
        return np.hstack([glob, self.vocabulary.transform(imgs)])


# ================================================================================== classifier
def _softmax(z: np.ndarray) -> np.ndarray:
    z = z - z.max(axis=-1, keepdims=True)
    e = np.exp(z)
    return e / e.sum(axis=-1, keepdims=True)


def _set_threads(n: int | None) -> None:
    if n:
        import torch

        torch.set_num_threads(int(n))


@register_property_model("appearance")
class AppearanceClassifier(TransformerMixin, PropertyModel):
    """Appearance property model: descriptors + a small torch MLP (see the module docstring).

    ``fit(X, y)`` / ``predict_proba(X)``: ``X`` is a sequence of images (see :func:`check_image`), or,
    with ``precomputed=True``, an ``(n_samples, n_features)`` array of descriptors.

    Args:
        hidden: hidden-layer width; epochs, lr, weight_decay, batch_size: Adam training settings.
        n_words, h_bins, s_bins, v_bins, sigmas, orientation_bins, magnitude_bins: descriptor settings.
        precomputed: ``X`` already holds descriptors.
        seed: torch / k-means seed; num_threads: torch threads used while training (None = default).
    """

    property_name = "appearance"

    def __init__(
        self,
        hidden: int = 64,
        epochs: int = 150,
        lr: float = 1e-2,
        weight_decay: float = 1e-4,
        batch_size: int = 64,
        n_words: int = 32,
        h_bins: int = 8,
        s_bins: int = 4,
        v_bins: int = 4,
        sigmas: tuple[float, ...] = (1.0, 2.0, 4.0),
        orientation_bins: int = 8,
        magnitude_bins: int = 4,
        precomputed: bool = False,
        seed: int = 0,
        num_threads: int | None = None,
    ):
        self.hidden = hidden
        self.epochs = epochs
        self.lr = lr
        self.weight_decay = weight_decay
        self.batch_size = batch_size
        self.n_words = n_words
        self.h_bins = h_bins
        self.s_bins = s_bins
        self.v_bins = v_bins
        self.sigmas = sigmas
        self.orientation_bins = orientation_bins
        self.magnitude_bins = magnitude_bins
        self.precomputed = precomputed
        self.seed = seed
        self.num_threads = num_threads

    def _features(self, X, fitting: bool = False) -> np.ndarray:
        if self.precomputed:
            try:  # scikit-learn's wording for sparse, complex, 1-D or empty input
                F = check_array(X, dtype=np.float64, ensure_all_finite=False)
            except TypeError as exc:  # not numbers
                raise TypeError(f"X must be a numeric (n_samples, n_features) descriptor array: {exc}") from None
            except ValueError as exc:
                raise AppearanceError(f"X must be a non-empty (n_samples, n_features) descriptor array: {exc}") from None
            if not np.all(np.isfinite(F)):
                raise AppearanceError("X contains NaN or infinite descriptor values")
            if not fitting and F.shape[1] != self.n_features_in_:
                raise AppearanceError(f"X has {F.shape[1]} features, but {type(self).__name__} is expecting "
                                      f"{self.n_features_in_} features as input (the number it was fitted with)")
            return F
        if fitting:
            self.descriptor_ = AppearanceDescriptor(
                self.h_bins, self.s_bins, self.v_bins, tuple(self.sigmas), self.orientation_bins,
                self.magnitude_bins, self.n_words, self.seed,
            ).fit(X)
        return self.descriptor_.transform(X)

    def transform(self, X) -> np.ndarray:
        """Descriptors ``(n_samples, n_features)`` of ``X`` (fitted descriptor)."""
        self._check_fitted()
        return self._features(X)

    def fit(self, X, y):
        import torch

        F = self._features(X, fitting=True)
        labels = self._check_labels(y, F.shape[0])
        self.classes_, yi = np.unique(labels, return_inverse=True)
        self.n_features_in_ = F.shape[1]
        self.mean_ = F.mean(axis=0)
        self.scale_ = F.std(axis=0) + 1e-6
        Z = (F - self.mean_) / self.scale_
        _set_threads(self.num_threads)
        torch.manual_seed(self.seed)
        k = len(self.classes_)
        net = torch.nn.Sequential(torch.nn.Linear(Z.shape[1], self.hidden), torch.nn.ReLU(), torch.nn.Linear(self.hidden, k))
        opt = torch.optim.Adam(net.parameters(), lr=self.lr, weight_decay=self.weight_decay)
        Xt = torch.as_tensor(Z, dtype=torch.float32)
        yt = torch.as_tensor(yi, dtype=torch.long)
        gen = torch.Generator().manual_seed(self.seed)
        n = Xt.shape[0]
        bs = max(1, min(int(self.batch_size), n))
        losses = []
        for _ in range(int(self.epochs)):
            perm = torch.randperm(n, generator=gen)
            total = 0.0
            for s in range(0, n, bs):
                idx = perm[s : s + bs]
                opt.zero_grad()
                loss = torch.nn.functional.cross_entropy(net(Xt[idx]), yt[idx])
                loss.backward()
                opt.step()
                total += loss.item() * len(idx)
            losses.append(total / n)
        self.loss_curve_ = np.array(losses)
        self.weights_ = [p.detach().numpy().astype(np.float64).copy() for p in net.parameters()]
        return self

    def __sklearn_tags__(self):
        tags = super().__sklearn_tags__()  # a transformer too: transform() gives the (n, n_features) descriptors
        # images unless precomputed: scikit-learn's estimator checks cannot generate those, so they only run
        # with precomputed=True (2-D descriptor arrays)
        tags.input_tags.two_d_array = bool(self.precomputed)
        return tags

    def predict_proba(self, X) -> np.ndarray:
        self._check_fitted()
        Z = (self._features(X) - self.mean_) / self.scale_
        W1, b1, W2, b2 = self.weights_
        h = np.maximum(Z @ W1.T + b1, 0.0)
        return _softmax(h @ W2.T + b2)


# ================================================================================== temporal model
def _check_sequences(sequences, where: str = "sequences") -> list[np.ndarray]:
    if isinstance(sequences, np.ndarray) and sequences.ndim == 2:
        sequences = [sequences]
    try:
        seqs = [np.asarray(s, dtype=np.float64) for s in sequences]
    except (TypeError, ValueError) as exc:
        raise AppearanceError(f"{where}: expected (T, D) arrays of per-frame features ({exc})") from exc
    if not seqs:
        raise AppearanceError(f"{where}: no sequences given")
    for i, s in enumerate(seqs):
        if s.ndim != 2 or s.shape[0] == 0 or s.shape[1] == 0:
            raise AppearanceError(f"{where}[{i}]: expected a non-empty (T, D) array, got shape {s.shape}")
        if not np.all(np.isfinite(s)):
            raise AppearanceError(f"{where}[{i}]: contains NaN or infinite values")
    d = {s.shape[1] for s in seqs}
    if len(d) != 1:
        raise AppearanceError(f"{where}: sequences have different feature sizes {sorted(d)}")
    return seqs


class TemporalSceneModel(PropertyModel):
    """LSTM scene classifier over image sequences (per-frame features in, per-frame probabilities out).

    ``fit(sequences, labels)``: ``sequences`` is a list of ``(T_i, D)`` feature arrays (one per image
    sequence, frames in time order), ``labels`` a list of ``(T_i,)`` state-name arrays.
    ``predict_proba(sequences)``: one ``(T, D)`` array -> ``(T, K)``; a list -> the rows of all
    sequences concatenated in order, ``(sum T_i, K)``.  Outputs are causal (frame ``t`` uses frames
    ``0..t``).  Training uses windows of ``window`` frames (stride ``window // 2``).

    Args:
        hidden: LSTM state size; epochs, lr, weight_decay, batch_size: Adam settings; window: training
        window length in frames; seed; num_threads: torch threads while training.
    """

    property_name = "appearance"

    def __init__(
        self,
        hidden: int = 32,
        epochs: int = 60,
        lr: float = 1e-2,
        weight_decay: float = 0.0,
        batch_size: int = 32,
        window: int = 24,
        seed: int = 0,
        num_threads: int | None = None,
    ):
        self.hidden = hidden
        self.epochs = epochs
        self.lr = lr
        self.weight_decay = weight_decay
        self.batch_size = batch_size
        self.window = window
        self.seed = seed
        self.num_threads = num_threads

    def _build(self, d: int, k: int):
        import torch

        class _Net(torch.nn.Module):
            def __init__(self, d: int, h: int, k: int):
                super().__init__()
                self.lstm = torch.nn.LSTM(d, h, batch_first=True)
                self.out = torch.nn.Linear(h, k)

            def forward(self, x):
                y, _ = self.lstm(x)
                return self.out(y)

        return _Net(d, int(self.hidden), k)

    def fit(self, X, y):
        import torch

        seqs = _check_sequences(X, "X")
        try:
            labs = [np.asarray(l).astype(str).reshape(-1) for l in y]
        except TypeError as exc:
            raise AppearanceError("y must be a list of per-frame label arrays, one per sequence") from exc
        if len(labs) != len(seqs):
            raise AppearanceError(f"{len(seqs)} sequences but {len(labs)} label arrays")
        for i, (s, l) in enumerate(zip(seqs, labs)):
            if len(l) != len(s):
                raise AppearanceError(f"sequence {i} has {len(s)} frames but {len(l)} labels")
        self._check_labels(np.concatenate(labs))
        self.classes_ = np.unique(np.concatenate(labs))
        index = {c: i for i, c in enumerate(self.classes_)}
        allf = np.concatenate(seqs)
        self.n_features_in_ = allf.shape[1]
        self.mean_ = allf.mean(axis=0)
        self.scale_ = allf.std(axis=0) + 1e-6
        w = max(2, int(self.window))
        xs, ys = [], []
        for s, l in zip(seqs, labs):
            z = (s - self.mean_) / self.scale_
            yi = np.array([index[c] for c in l])
            if len(z) <= w:
                pad = w - len(z)
                xs.append(np.vstack([z, np.repeat(z[-1:], pad, 0)]))
                ys.append(np.concatenate([yi, np.full(pad, -100)]))  # -100: ignored by cross_entropy
                continue
            for st in list(range(0, len(z) - w + 1, max(1, w // 2))) + [len(z) - w]:
                xs.append(z[st : st + w])
                ys.append(yi[st : st + w])
        _set_threads(self.num_threads)
        torch.manual_seed(self.seed)
        net = self._build(self.n_features_in_, len(self.classes_))
        opt = torch.optim.Adam(net.parameters(), lr=self.lr, weight_decay=self.weight_decay)
        Xt = torch.as_tensor(np.array(xs), dtype=torch.float32)
        Yt = torch.as_tensor(np.array(ys), dtype=torch.long)
        gen = torch.Generator().manual_seed(self.seed)
        n = Xt.shape[0]
        bs = max(1, min(int(self.batch_size), n))
        k = len(self.classes_)
        losses = []
        for _ in range(int(self.epochs)):
            perm = torch.randperm(n, generator=gen)
            total = 0.0
            for s in range(0, n, bs):
                idx = perm[s : s + bs]
                opt.zero_grad()
                loss = torch.nn.functional.cross_entropy(net(Xt[idx]).reshape(-1, k), Yt[idx].reshape(-1), ignore_index=-100)
                loss.backward()
                opt.step()
                total += loss.item() * len(idx)
            losses.append(total / n)
        self.loss_curve_ = np.array(losses)
        self.state_ = {name: p.detach().numpy().copy() for name, p in net.state_dict().items()}
        return self

    def __sklearn_tags__(self):
        tags = super().__sklearn_tags__()
        tags.input_tags.two_d_array = False  # X is a list of (T, D) sequences: scikit-learn's data checks do not apply
        return tags

    def predict_proba(self, X) -> np.ndarray:
        import torch

        self._check_fitted()
        seqs = _check_sequences(X, "X")
        if seqs[0].shape[1] != self.n_features_in_:
            raise AppearanceError(f"X has {seqs[0].shape[1]} features per frame, the model was fitted with {self.n_features_in_}")
        net = self._build(self.n_features_in_, len(self.classes_))
        net.load_state_dict({k: torch.as_tensor(v) for k, v in self.state_.items()})
        net.eval()
        out = []
        with torch.no_grad():
            for s in seqs:
                z = torch.as_tensor(((s - self.mean_) / self.scale_)[None], dtype=torch.float32)
                out.append(torch.softmax(net(z)[0], dim=-1).numpy().astype(np.float64))
        return np.concatenate(out)
